/* The model under the FMI instance layer (fmi_instance.h): this FMU's is the plant. A model
 * provides PlantModel, PLANT_MESSAGE_SIZE, plant_set_defaults, plant_initialize, plant_advance,
 * plant_time, plant_real_slot, plant_boolean_slot, plant_get_integer, plant_var_name and the
 * generated table (PLANT_VARS, PLANT_GUID, PLANT_VR_MAX, VR_time); it may define
 * FI_MODEL_RESOURCES, the function that reads the FMU's resources at instantiation. */
#ifndef FMI_MODEL_H
#define FMI_MODEL_H

#include "plant_model.h"

#endif /* FMI_MODEL_H */
