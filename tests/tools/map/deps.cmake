# The tests run the relazy-map binary: build it first.
add_dependencies(${RELAZY_TEST} relazy-map)
