# src/idm holds two libraries: d2e_idm_core (inference loop, timestamp handling, metrics,
# pseudo-label output; no libtorch) in core.cmake, and d2e_idm (the libtorch model, training,
# checkpoints) in torch.cmake. libtorch is linked only by d2e_idm.
include(${CMAKE_CURRENT_LIST_DIR}/core.cmake OPTIONAL)
include(${CMAKE_CURRENT_LIST_DIR}/torch.cmake OPTIONAL)
