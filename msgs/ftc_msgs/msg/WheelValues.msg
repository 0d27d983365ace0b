# One value per named wheel (no implied order). Unit, frame and sign are those of the field
# that uses this type. Seed 000 numbers the wheels 1 = front_right, 2 = front_left,
# 3 = rear_left, 4 = rear_right; code maps names through ftc_common.wheels only.
float64 front_left
float64 front_right
float64 rear_left
float64 rear_right
