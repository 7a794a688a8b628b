# The path-tracking error's cost term: SE(3) (header-only) and the solver's cost-term interface.
target_link_libraries(${RELAZY_MODULE} PUBLIC relazy_estimator_lie relazy_estimator_solver)
