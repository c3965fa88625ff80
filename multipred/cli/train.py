"""``multipred train``: fit one model on a data folder and save it."""

from __future__ import annotations

from multipred.experiments.profiles import PROFILES
from multipred.experiments.single import AMORTISE_SAMPLES

HELP = "train one model (MultiPredNet or a JMVAE) on a data set and save it"
DESCRIPTION = (
    "Fit the chosen model on the training set of DATA (a folder with train.npz, as written by "
    "'multipred simulate', or a single Dataset .npz) with the chosen profile's settings, and save "
    "the model, its preprocessing and its settings into the folder OUT, for 'multipred evaluate' "
    "and 'multipred export'. A MultiPredNet also gets its amortised first guess (the start of "
    "online inference), fitted on a subset of the training set.")


def add_arguments(p):
    p.add_argument("--model", required=True, choices=["multipred", "jmvae-zero", "jmvae-kl"],
                   help="which model to train")
    p.add_argument("--data", required=True, help="data folder (train.npz, ...) or one .npz file")
    p.add_argument("--out", required=True, help="folder to write the trained model into")
    p.add_argument("--profile", choices=sorted(PROFILES), default="quick",
                   help="training settings: 'quick' (few epochs) or 'paper' (200 epochs)")
    p.add_argument("--epochs", type=int, default=None, help="override the profile's epochs")
    p.add_argument("--modalities", nargs="+", default=None, metavar="NAME",
                   help="the senses to train on, by name (visual, tactile, range, "
                        "visual_right); default: every one the training set holds except the "
                        "right eye (visual, tactile and, when recorded, range)")
    p.add_argument("--seed", type=int, default=0, help="seed of the model")
    p.add_argument("--no-amortise", dest="amortise", action="store_false",
                   help="MultiPredNet: do not fit the amortised first guess that the online "
                        "localiser and the exported runtime start from")
    p.add_argument("--amortise-samples", type=int, default=AMORTISE_SAMPLES, metavar="N",
                   help="MultiPredNet: fit the amortised guess on N evenly spaced training "
                        "samples (costs one inference of them per drop-out condition)")
    p.add_argument("--no-resume", dest="resume", action="store_false",
                   help="keep no checkpoints (by default OUT/checkpoints/ holds one every 10 "
                        "epochs, and the same command continues from it after an interruption)")


def run(args) -> int:
    from multipred.cli._options import check_seeds
    from multipred.cli._output import check_folder_output, writing
    from multipred.experiments.single import train_model

    check_seeds(args.seed)
    if args.epochs is not None and args.epochs < 1:
        raise ValueError(f"--epochs must be >= 1, got {args.epochs}")
    if args.amortise_samples < 2:
        raise ValueError(f"--amortise-samples must be >= 2, got {args.amortise_samples}")
    out = check_folder_output(args.out, command="train", inputs=[args.data], model=args.model,
                              owned=_older_same_model(args.model))
    with writing(out):
        out = train_model(args.model, args.data, out, profile=args.profile, seed=args.seed,
                          epochs=args.epochs, resume=args.resume, amortise=args.amortise,
                          amortise_samples=args.amortise_samples,
                          modalities=args.modalities)
    print(f"trained {args.model}; saved in {out}")
    return 0


def _older_same_model(model):
    """Accept, without a record, a folder holding only the checkpoints of an interrupted
    ``train``, or one an older multipred trained ``model`` into (entry.json)."""
    def owned(folder, record):
        import json

        from multipred.cli._output import LOCK

        if record is not None:
            return False
        if {p.name for p in folder.iterdir()} <= {"checkpoints", LOCK}:
            return True
        try:
            return json.loads((folder / "entry.json").read_text())["model"] == model
        except (OSError, ValueError, KeyError, TypeError):
            return False
    return owned
