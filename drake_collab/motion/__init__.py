"""Recorded motion: :class:`~drake_collab.motion.trajectory.Trajectory` (one body's poses over
time) and :class:`~drake_collab.motion.demo.CollaborativeDemo` (the robot's part, the human's part
and the other tracked bodies), the names of body segments (:mod:`~drake_collab.motion.segments`)
and the defects recordings carry (:mod:`~drake_collab.motion.defects`: copied tracks, speed spikes).
"""
