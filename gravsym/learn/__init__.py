"""Stage 6, learning: gravity torques from measured static data, when no closed form can be
derived or to compare with the HomeRehab paper's learned models.

- :mod:`.structured`: :class:`~.structured.StructuredGravity`, gravity's own form (base
  regressor or energy model with sparse selection) and a bounded residual;
- :mod:`.compare`: the paper's eight estimators, Tables II and III, region hold-outs;
- :mod:`.virtual`: the virtual HomeRehab (friction band, noise, springs and cables);
- :mod:`.validate`: the 120-point hold-still experiment, Figs. 6 and 7;
- :mod:`.persist`: model files safe to load (JSON of plain numbers, no pickle, no archive);
- :mod:`.schema`: the model file's schema and bounds, checked whole at load;
- :mod:`.arrays`: fitted trees as node arrays and gravsym's NumPy evaluator of them;
- :mod:`.data`: measurement files for learning;
- :mod:`.accuracy`: the pose-grouped cross-validated accuracy of a model as written.
"""

__all__ = ["StructuredGravity"]


def __getattr__(name):
    # scikit-learn is imported by the learners only, not by the command line's parser (the
    # choices of --model live in .compare, which imports NumPy alone)
    if name == "StructuredGravity":
        from .structured import StructuredGravity

        return StructuredGravity
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
