"""The paper preset: the paper's printed model (:mod:`flmgen.paper.model`), its audit and comparison."""

from flmgen.model.presets import register_preset

register_preset("paper", "flmgen.paper.model")
