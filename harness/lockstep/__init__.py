"""The lock-step episode: the emulated dVRK with the production controller (`rig`), built
from the bench its scenario and task describe (`scenario_bench`), the endoscope's link
(`camera_link`), the one tick loop (`episode.run_episode`) and the `Task` protocol that
target reaching and the suture implement. Imports no task."""
