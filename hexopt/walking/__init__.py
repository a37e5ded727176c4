"""Walking with the body level: the wave gait (:mod:`~hexopt.walking.gait`), each leg's closed
form on the ground plane (:mod:`~hexopt.walking.legs`) and the control loop over the real
drivers (:mod:`~hexopt.walking.walker`, ``hexopt walk``). NumPy only: it runs on the robot."""
