"""The lock-step episode: the emulated dVRK with the production controller (`rig`), the
endoscope's link (`camera_link`), C-IAC's wiring, the one tick loop (`episode.run_episode`)
and the `Task` protocol that target reaching and the suture implement. Imports no task."""
