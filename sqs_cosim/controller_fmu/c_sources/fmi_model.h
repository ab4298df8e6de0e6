/* The model under the FMI instance layer (fmus/plant/fmi_instance.h, shared with the plant
 * FMU): this FMU's is the SQS controller (ctrl_model.h). */
#ifndef FMI_MODEL_H
#define FMI_MODEL_H

#include "ctrl_model.h"

#endif /* FMI_MODEL_H */
