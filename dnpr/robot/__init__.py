"""The robot floor, under planning and sysid: the object model with its checks
(``objects``), the UR5e limit check and servoJ export (``export``), and the one knot
trajectory type that plans and sysid motions share (``trajectory``)."""
