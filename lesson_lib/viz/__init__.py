"""Pictures of the lessons: meshcat scenes and animations (``meshcat_scene``) and the
matplotlib figures the notebooks share (``plots``).  The visualiser only reads what the
rest of lesson_lib produces (the ArmModel, Episode records); it changes nothing."""
