"""The ``relpose`` benchmark (:mod:`.benchmark`): image pairs with ground-truth poses (:mod:`.pairs`,
:mod:`.trajectory`), pose errors (:mod:`.pose_errors`) and their accuracies (:mod:`.metrics`)."""
