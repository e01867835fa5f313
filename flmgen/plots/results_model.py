"""The model a results folder is drawn with, checked to be the run's.

:func:`results_model` loads the model from the folder ``metrics.json`` records
(:mod:`flmgen.model.identity`) and refuses it when its description hash or its
source hash differs (the model was re-derived or replaced since the run);
results that record no folder (written by an older flmgen) are drawn with the
model found by name, which is said in a notice. ``--model`` overrides. The
model's states and inputs must be the CSV's columns.
"""

from __future__ import annotations

import os
from pathlib import Path

from flmgen.errors import ModelError, ParameterError
from flmgen.model.geometry import require_drawable
from flmgen.model.identity import description_hash, model_identity
from flmgen.plots.results import Results


def _model_error(results: Results, exc: ModelError, where: str) -> ModelError:
    return ModelError(f"the run's model {where} (recorded in {results.folder / 'metrics.json'}) cannot be "
                      f"loaded: {exc}; pass --model NAME_OR_FOLDER to draw the run with another model")


def _not_the_run_model(results: Results, where: str, what: str, now: str | None, then: str) -> ModelError:
    return ModelError(
        f"the model at {where} is not the one that produced {results.folder}: its {what} is {now}, the run's "
        f"(metrics.json) is {then}; it was re-derived or replaced since the run. "
        "Pass --model NAME_OR_FOLDER to draw the run with another model")


def _check_fit(results: Results, model) -> None:
    """The model's states and inputs are the CSV's (ModelError naming the missing and extra columns)."""
    csv_states, states = tuple(results.state_names), tuple(model.state_names)
    if csv_states != states:
        missing = [n for n in states if n not in csv_states]
        extra = [n for n in csv_states if n not in states]
        why = []
        if missing:
            why.append(f"{results.case}.csv lacks the column(s) {', '.join(missing)}")
        if extra:
            why.append(f"{results.case}.csv has state column(s) {', '.join(extra)} the model does not have")
        if not why:
            why.append(f"{results.case}.csv has them in another order")
        raise ModelError(f"model {model.name!r} has states {', '.join(states)} but {'; '.join(why)} "
                         f"({', '.join(csv_states)}); pass the run's model with --model")
    if len(results.input_names) != model.n_inputs:
        raise ModelError(
            f"model {model.name!r} has {model.n_inputs} input(s) but {results.case}.csv has "
            f"{len(results.input_names)} ({', '.join(results.input_names)}); pass the run's model with --model"
        )


def results_model(results: Results, model_name: str | None = None):
    """The model to draw *results* with, and notes for the user (see the module docstring).

    Parameters
    ----------
    results : Results
    model_name : str, optional
        Draw with this model (a name, folder or ``paper``) instead of the run's.

    Returns
    -------
    model : flmgen.model.loader.Model
        Loaded with the NumPy backend (drawing needs only its mode shapes).
    notes : list of str
        That the model was found by name (results recording no folder), or that
        the ``--model`` model is not the run's.

    Raises
    ------
    ModelError
        The model cannot be found, loaded or drawn; the model at the recorded
        folder is not the run's (a description or source hash differs); its
        states or inputs do not match the CSV's.
    """
    from flmgen.model.loader import load_model
    from flmgen.model.presets import preset_names

    info = results.metrics["model"]
    for key in ("name", "path", "description_hash", "source_hash"):
        if info.get(key) is not None and not (isinstance(info[key], str) and info[key]):
            raise ParameterError(f"{results.folder / 'metrics.json'}: model.{key} must be a non-empty string or "
                                 f"null, got {info[key]!r}")
    run_name = info.get("name")
    run_path = info.get("path")
    run_desc = info.get("description_hash")
    run_src = info.get("source_hash")
    notes = []
    if model_name is not None:
        model = load_model(model_name)
        require_drawable(model)
        _check_fit(results, model)
        ident = model_identity(model)
        differs = ((run_desc and ident["description_hash"] != run_desc)
                   or (run_src and model.source_hash != run_src)
                   or ("path" in info and ident["path"] != run_path))
        if differs:
            run = f"{run_name!r}" + (f" at {run_path}" if run_path else "")
            run += f", description hash {run_desc[:12]}" if run_desc else ""
            run += f", source hash {run_src[:12]}" if run_src else ""
            notes.append(f"drawing the recorded states with model {model.name!r} ({ident['path'] or 'built in'}) "
                         f"as --model asks; the run used {run}")
        return model, notes
    if "path" in info:  # the run recorded its model's folder
        if run_path is None:  # a model without folder: a built-in preset
            if run_name not in preset_names():
                raise ModelError(f"{results.folder / 'metrics.json'} records no folder for model {run_name!r}; "
                                 "pass --model NAME_OR_FOLDER")
            where = f"{run_name!r} (built in)"
            try:
                model = load_model(run_name)
            except ModelError as exc:
                raise _model_error(results, exc, where) from exc
        else:
            where = str(run_path)
            if not Path(run_path).is_dir():
                raise ModelError(f"the run's model folder {run_path} (recorded in "
                                 f"{results.folder / 'metrics.json'}) does not exist any more; pass --model "
                                 "NAME_OR_FOLDER to draw the run with another model")
            try:
                model = load_model(Path(run_path))
            except ModelError as exc:
                raise _model_error(results, exc, where) from exc
            if run_desc and description_hash(run_path) != run_desc:
                raise _not_the_run_model(results, where, "description hash (model.json content_hash)",
                                         description_hash(run_path), run_desc)
    else:  # written before the folder was recorded: the model of that name now
        if not run_name:
            raise ModelError(f"{results.folder}/metrics.json names no model; pass --model")
        try:
            model = load_model(run_name)
        except ModelError as exc:
            raise ModelError(f"the run's model {run_name!r} (from metrics.json): {exc}; or pass --model") from exc
        where = str(os.path.abspath(model.folder)) if model.folder is not None else f"{run_name!r} (built in)"
        notes.append(f"{results.folder / 'metrics.json'} records no model folder (written by an older flmgen): "
                     f"drawing with the model found by name, {run_name!r} at {where}; if it was re-derived "
                     "since the run, pass the run's model with --model")
    if run_src and model.source_hash != run_src:
        raise _not_the_run_model(results, where, "source hash (SOURCE_HASH)", model.source_hash, run_src)
    require_drawable(model)
    _check_fit(results, model)
    return model, notes
