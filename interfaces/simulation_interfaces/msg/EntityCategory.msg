# Coarse category of a simulated entity.
uint8 CATEGORY_OBJECT         = 0    # generic or unspecified
uint8 CATEGORY_ROBOT          = 1    # mobile robots, arms, drones
uint8 CATEGORY_HUMAN          = 2    # simulated people
uint8 CATEGORY_DYNAMIC_OBJECT = 4    # other moving things (vehicles, animals)
uint8 CATEGORY_STATIC_OBJECT  = 5    # things that do not move

uint8 category
