"""The learners' names, importable without NumPy or scikit-learn (the command line's
``--model`` choices, the model file's schema)."""

TABLE3 = ("extra_trees", "knn", "linear", "ridge", "lasso", "random_forest", "decision_tree", "gradient_boosting")
"""The HomeRehab paper's eight estimators, in its Table III order."""

MODEL_NAMES = TABLE3 + ("structured",)
"""Every ``--model``: the paper's eight and gravsym's structured learner."""
