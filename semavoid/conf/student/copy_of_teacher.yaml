# Self-distillation (the paper): the student is the teacher's architecture, initialised with its weights.
init: teacher
detector: ${teacher}
