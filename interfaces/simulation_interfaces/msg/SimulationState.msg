# Simulation states of SetSimulationState / GetSimulationState.
uint8 STATE_STOPPED          = 0     # paused and reset (the usual state at launch)
uint8 STATE_PLAYING          = 1
uint8 STATE_PAUSED           = 2
uint8 STATE_QUITTING         = 3     # the simulator is exiting
uint8 STATE_NO_WORLD         = 4     # no world loaded
uint8 STATE_LOADING_WORLD    = 5     # a world is being loaded

uint8 state
