"""MORTAR: noisy data collection, the STL-score predictor and targeted-BIM repair."""
from mortar_bench.mortar.dataset import Dataset
from mortar_bench.mortar.predictor import FastPredictor, FitError, LabelBalanceError, TrainedPredictor, fit
from mortar_bench.mortar.repair import MortarRepairer, RepairedPolicy, Repairer, RepairWrapper, TorchMortarRepairer

__all__ = [
    "Dataset", "FastPredictor", "FitError", "LabelBalanceError", "MortarRepairer", "RepairWrapper", "RepairedPolicy",
    "Repairer", "TorchMortarRepairer", "TrainedPredictor", "fit",
]
