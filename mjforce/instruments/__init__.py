"""The robot's instruments between the truth and the plugins: ``sensors`` (encoder and force
sensor models) and ``actuators`` (the motor models between the commanded and applied torque)."""
