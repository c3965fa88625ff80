"""The models of the paper's comparison behind one small interface, for the runner.

Every entry offers ``fit(inputs)``, ``save(folder)`` / ``load(folder)``, ``represent(inputs)``
(a ``(n, latent)`` array, or ``None`` for a model that only gives distances),
``distances(query, reference)`` (``(n_q, n_r)``; 1 - Pearson of the representations unless the
model defines its own) and ``reconstruct(inputs)`` (every modality, or ``None``). ``inputs`` is a
modality dict of preprocessed arrays; drop-out is a dict without the missing modality.
"""

from __future__ import annotations

import json
import time
import zlib
from pathlib import Path

import numpy as np

from multipred._io import atomic_write
from multipred.experiments.profiles import Profile

#: trainable models save a checkpoint every this many epochs into their stage's work folder, so
#: that an interrupted paper-size run resumes from the last checkpoint instead of from scratch
CHECKPOINT_EVERY = 10

MODEL_NAMES = ("multipred", "jmvae-zero", "jmvae-kl", "random", "templates")
LABELS = {"multipred": "MultiPredNet", "jmvae-zero": "JMVAE-zero", "jmvae-kl": "JMVAE-kl",
          "random": "Random", "templates": "Templates"}


def correlation_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``1 - Pearson`` between every row of ``a`` and every row of ``b``."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    a = a - a.mean(1, keepdims=True)
    b = b - b.mean(1, keepdims=True)
    na = np.linalg.norm(a, axis=1, keepdims=True)
    nb = np.linalg.norm(b, axis=1, keepdims=True)
    if (na == 0).any() or (nb == 0).any():
        raise ValueError("a representation is constant across its dimensions; its correlation "
                         "distance is undefined")
    return 1.0 - (a / na) @ (b / nb).T


class _Entry:
    name = ""
    trainable = True
    generative = False

    def __init__(self, profile: Profile, seed: int, image_shape: tuple[int, int, int]):
        self.profile = profile
        self.seed = int(seed)
        self.image_shape = tuple(image_shape)

    def settings(self) -> dict:
        """What determines the trained model (enters the stage key)."""
        return {"name": self.name, "seed": self.seed, "modalities": self.profile.modalities,
                "latent": self.profile.latent}

    def eval_settings(self) -> dict:
        """Settings of representation inference (enter the evaluation stage's key)."""
        return {}

    def fit(self, inputs: dict, scratch: Path | None = None) -> dict:
        """Train on ``inputs``; ``scratch`` is a folder for resumable checkpoints."""
        return {}

    def _fit_resumable(self, scratch, filename, *, new, load, epochs_done, fit_chunk,
                       epochs: int, save=None) -> dict:
        """Train ``epochs`` epochs in chunks of :data:`CHECKPOINT_EVERY`, saving a checkpoint
        into ``scratch`` after each chunk and starting from one if it is there.

        Beside the checkpoint, ``<filename>.json`` holds the epochs it holds and the training
        seconds spent on them, so ``train_seconds`` of a resumed run counts every attempt (work
        lost after an attempt's last checkpoint excluded); ``None`` if that record is missing.
        ``save(model, path)`` writes a checkpoint (default ``model.save(path)``).
        """
        ckpt = Path(scratch) / filename if scratch is not None else None
        record = ckpt.with_name(ckpt.name + ".json") if ckpt is not None else None
        prior: float | None = 0.0
        if ckpt is not None and ckpt.exists():
            self.model = load(ckpt)
            resumed = epochs_done(self.model)
            info = json.loads(record.read_text()) if record.exists() else {}
            prior = info.get("seconds") if info.get("epochs") == resumed else None
        else:
            self.model, resumed = new(), 0
        done, t0 = resumed, time.perf_counter()

        def spent():
            return None if prior is None else prior + time.perf_counter() - t0

        while done < epochs:
            k = min(CHECKPOINT_EVERY, epochs - done)
            fit_chunk(k)
            done += k
            if ckpt is not None and done < epochs:
                (save or (lambda m, p: m.save(p)))(self.model, ckpt)
                text = json.dumps({"epochs": done, "seconds": spent()})
                atomic_write(record, lambda p, text=text: Path(p).write_text(text))
        return {"epochs": epochs, "resumed_from_epoch": resumed, "train_seconds": spent(),
                "history": history_columns(self.model.history_)}

    def save(self, folder: Path) -> None:
        pass

    def load(self, folder: Path) -> None:
        pass

    def represent(self, inputs: dict, tag: str = "") -> np.ndarray | None:
        """``(n, latent)`` representations of ``inputs``; ``tag`` names the data set."""
        raise NotImplementedError

    def distances(self, query: dict, reference: dict, tags: tuple[str, str] = ("", "")):
        """``(n_q, n_r)`` distances between query and reference samples."""
        return correlation_distances(self.represent(query, tags[0]),
                                     self.represent(reference, tags[1]))

    def reconstruct(self, inputs: dict, z: np.ndarray | None = None) -> dict | None:
        """Every modality rebuilt from ``inputs`` (``z``: their representations, if known)."""
        return None


class MultiPredEntry(_Entry):
    """MultiPredNet with the profile's sizes and training settings."""

    name = "multipred"
    generative = True

    def settings(self):
        train = {k: v for k, v in self.profile.pcn.items() if k not in ("max_iter", "tol")}
        return {**super().settings(), "pcn": train}

    def eval_settings(self):
        return {k: self.profile.pcn[k] for k in ("max_iter", "tol")}

    def _new(self):
        from multipred.pcn import MultiPredNet

        return MultiPredNet(modalities=self.profile.modalities, latent=self.profile.latent,
                            seed=self.seed)

    def fit(self, inputs, scratch=None):
        from multipred.pcn import MultiPredNet

        cfg = self.profile.pcn
        # exact resumption: the checkpoint holds the training causes and the random state
        return self._fit_resumable(
            scratch, "checkpoint.npz", new=self._new, load=MultiPredNet.load,
            epochs_done=lambda m: len(m.history_), epochs=cfg["epochs"],
            fit_chunk=lambda k: self.model.fit(
                inputs, epochs=k, batch_size=cfg["batch_size"],
                inference_steps=cfg["inference_steps"], shuffle=cfg["shuffle"], progress=True))

    def save(self, folder):
        self.model.save(Path(folder) / "model.npz")

    def load(self, folder):
        from multipred.pcn import MultiPredNet

        self.model = MultiPredNet.load(Path(folder) / "model.npz")

    def represent(self, inputs, tag=""):
        cfg = self.profile.pcn
        return self.model.transform(inputs, max_iter=cfg["max_iter"], tol=cfg["tol"])

    def represent_many(self, items: dict) -> dict:
        """``represent`` of every entry of ``items`` (key -> inputs) in one batched run."""
        cfg = self.profile.pcn
        keys = list(items)
        res = self.model.infer_many([items[k] for k in keys], max_iter=cfg["max_iter"],
                                    tol=cfg["tol"])
        return {k: r["latent"] for k, r in zip(keys, res)}

    def reconstruct(self, inputs, z=None):
        if z is not None:  # the network's own generative path from the inferred latent
            return self.model.decode(z)
        cfg = self.profile.pcn
        return self.model.reconstruct(inputs, max_iter=cfg["max_iter"], tol=cfg["tol"])


class JMVAEEntry(_Entry):
    """JMVAE-zero or JMVAE-kl with the profile's sizes; a missing modality enters as zeros."""

    generative = True

    def __init__(self, kind: str, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.kind = kind
        self.name = f"jmvae-{kind}"

    def settings(self):
        return {**super().settings(), "jmvae": self.profile.jmvae}

    def fit(self, inputs, scratch=None):
        from multipred.baselines import JMVAE

        cfg = dict(self.profile.jmvae)
        epochs, batch = cfg.pop("epochs"), cfg.pop("batch_size")
        # exact resumption: the checkpoint also holds Adam's state and both generators' states
        # (the exported model.pt does not)
        return self._fit_resumable(
            scratch, "checkpoint.pt", save=lambda m, p: m.save(p, training_state=True),
            new=lambda: JMVAE(kind=self.kind, modalities=self.profile.modalities,
                              latent=self.profile.latent, seed=self.seed, **cfg),
            load=JMVAE.load, epochs_done=lambda m: m.n_epochs_, epochs=epochs,
            fit_chunk=lambda k: self.model.fit(inputs, epochs=k, batch_size=batch,
                                               progress=True))

    def save(self, folder):
        self.model.save(Path(folder) / "model.pt")

    def load(self, folder):
        from multipred.baselines import JMVAE

        self.model = JMVAE.load(Path(folder) / "model.pt")

    def represent(self, inputs, tag=""):
        return self.model.transform(inputs)

    def reconstruct(self, inputs, z=None):
        return self.model.reconstruct(inputs)


class RandomEntry(_Entry):
    """The paper's control: random representations, one fixed draw per sample."""

    name = "random"
    trainable = False

    def represent(self, inputs, tag=""):
        from multipred.analysis import random_control

        n = next(iter(inputs.values())).shape[0]
        # one draw per data set, whatever the drop-out condition, as in the paper
        return random_control(n, self.profile.latent, seed=self.seed + zlib.crc32(tag.encode()))


class TemplateEntry(_Entry):
    """Local-view template matching (RatSLAM / ViTa-SLAM style): distances only."""

    name = "templates"
    trainable = False

    def represent(self, inputs, tag=""):
        return None

    def distances(self, query, reference, tags=("", "")):
        from multipred.baselines.templates import TemplateMatcher

        # ViTa-SLAM's combination: visual error / 0.25 plus the tactile error; under drop-out
        # only the remaining modality's error
        weight = 1.0 if "tactile" in query else 0.0
        matcher = TemplateMatcher(visual_scale=0.25, tactile_weight=weight,
                                  image_shape=self.image_shape)
        # a set against itself: the matcher's within-set mode computes each pair once and
        # mirrors it, which gives exactly the full product's values (the shifts run both ways)
        return matcher.distances(query, None if reference is query else reference)


def make_entry(name: str, profile: Profile, seed: int, image_shape) -> _Entry:
    """The runner's entry for model ``name`` (one of :data:`MODEL_NAMES`)."""
    if name == "multipred":
        return MultiPredEntry(profile, seed, image_shape)
    if name in ("jmvae-zero", "jmvae-kl"):
        return JMVAEEntry(name.split("-")[1], profile, seed, image_shape)
    if name == "random":
        return RandomEntry(profile, seed, image_shape)
    if name == "templates":
        return TemplateEntry(profile, seed, image_shape)
    raise ValueError(f"unknown model {name!r}; choose from {list(MODEL_NAMES)}")


def history_columns(history) -> dict:
    """A model's training history as ``{quantity: [one value per epoch]}``.

    MultiPredNet keeps a list of per-epoch dicts (nested dicts, e.g. per-layer errors, become
    ``"mse/visual/0"``-style keys); JMVAE keeps a dict of lists already.
    """
    if isinstance(history, dict):
        return _jsonable(history)
    cols: dict = {}

    def put(prefix, value, row):
        if isinstance(value, dict):
            for k, v in value.items():
                put(f"{prefix}/{k}" if prefix else str(k), v, row)
        elif isinstance(value, (list, tuple)):
            for k, v in enumerate(value):
                put(f"{prefix}/{k}", v, row)
        else:
            cols.setdefault(prefix, [None] * row).append(value)

    for row, entry in enumerate(history):
        put("", entry, row)
    cols.pop("epoch", None)
    return _jsonable(cols)


def _jsonable(obj):
    return json.loads(json.dumps(obj, default=lambda o: np.asarray(o).tolist()))
