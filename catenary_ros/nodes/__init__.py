"""ROS 2 nodes of catenary_ros: `sim` (the live model), `controller` (example active pantograph), `replay`.

The nodes hold no physics: they convert between the ROS-free core (`catenary_ros.core`) and ROS messages, pace
simulated time against the wall clock and handle commands, services and parameters. The pure logic (actuator
command handling, pacing, parameter validation, the control law, lockstep bookkeeping) lives in small modules
next to the nodes so it can be unit-tested without ROS.
"""
