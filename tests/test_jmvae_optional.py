"""JMVAE without torch: the package still imports, and using JMVAE names the pip extra."""

import importlib
import subprocess
import sys
import textwrap

import pytest

import multipred._optional


def test_importing_the_package_does_not_import_torch():
    code = textwrap.dedent("""
        import sys
        import multipred, multipred.baselines
        from multipred.baselines import JMVAE
        import multipred.baselines.jmvae
        assert "torch" not in sys.modules, "torch was imported"
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_jmvae_without_torch_names_the_extra(monkeypatch):
    real = importlib.import_module

    def no_torch(name, *args, **kwargs):
        if name == "torch" or name.startswith("torch."):
            raise ModuleNotFoundError("No module named 'torch'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(multipred._optional.importlib, "import_module", no_torch)
    from multipred.baselines import JMVAE

    with pytest.raises(ImportError, match=r"multipred\[jmvae\]") as info:
        JMVAE(kind="zero")
    assert "JMVAE" in str(info.value) and "torch" in str(info.value)
    with pytest.raises(ImportError, match=r"multipred\[jmvae\]"):
        JMVAE.load("model.pt")


def test_unknown_attribute_of_baselines():
    import multipred.baselines

    with pytest.raises(AttributeError, match="NoSuchModel"):
        multipred.baselines.NoSuchModel  # noqa: B018
    assert "JMVAE" in dir(multipred.baselines)
