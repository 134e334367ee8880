"""Everything that builds or queries a Drake diagram: the robot, Drake's IK, exact SceneGraph
clearances, and Toppra retiming.
"""
