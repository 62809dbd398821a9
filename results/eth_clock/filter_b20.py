"""Best-of-20 on validation with the input filter off and on (the head's 20 hypotheses read the same filtered input
as the mean): python results/eth_clock/filter_b20.py eth,hotel,univ,zara1,zara2 > results/eth_clock/filter_b20.txt"""
import dataclasses, sys, torch
torch.set_num_threads(1)
from predictor.data.eth_ucy import DataConfig, load_split
from predictor.model.rollout import predict
from predictor.training.checkpoint import load_checkpoint
from predictor.use.api import scorer_for
from predictor.evaluation.record import sample_metrics
for fold in sys.argv[1].split(","):
  for fusion in ("crowd", "none"):
    path = f"predictor/assets/{fold}_{fusion}.pt"
    model, ck = load_checkpoint(path, "cpu"); scorer = scorer_for(ck, model, None, True, source=path)
    for version in (("sgan", "original") if fold != "eth" else ("sgan",)):
        ws = load_split(DataConfig(fold=fold, eth_version=version), "val")
        out = []
        for last in (0, 5):
            model.config = dataclasses.replace(model.config, denoise_last=last)
            det, draws = predict(model, ws, scorer, 256, 400000, 20, 0, "cpu")
            fig, b_ade, b_fde = sample_metrics(draws, ws, "pedestrian")
            out.append(f"last {last}: b20 {b_ade.mean():.4f}/{b_fde.mean():.4f}")
        print(fold, fusion, version, " | ".join(out), flush=True)
