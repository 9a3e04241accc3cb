"""quadgs: ground station, simulator and recording analyzer for the thesis quadrotor."""
