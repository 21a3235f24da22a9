# Outcome of a simulation interface call. Codes above 100 are defined by each service.
uint8 RESULT_FEATURE_UNSUPPORTED   = 0    # see GetSimulatorFeatures
uint8 RESULT_OK                    = 1
uint8 RESULT_NOT_FOUND             = 2    # e.g. no entity of that name
uint8 RESULT_INCORRECT_STATE       = 3    # the simulator is in the wrong state for the call
uint8 RESULT_OPERATION_FAILED      = 4    # supported, but it did not succeed

uint8 result
string error_message
