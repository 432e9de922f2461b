"""Online surgeme recognition: features, the Transformer and its model file, the post-processing filters.

The package re-exports nothing, so that importing `features`, `filters` or `grammar` does not
load torch; only `model` and `online` do. Typical use in the controller:

    from controller.recognition.model import load_model
    from controller.recognition.online import OnlineSurgemeClassifier

    model = load_model("surgeme.srm")
    recogniser = OnlineSurgemeClassifier(model)        # a SurgemeSource (EMA 10 + threshold 0.8)
    # or OnlineSurgemeClassifier(model, PostConfig(kind="grammar")): the grammar in the model file
    recogniser.update(now, master_left, master_right, psm_left, psm_right)  # every tick
    surgeme = recogniser.current(now)                  # None while undecided
"""
