# The tests run the relazy-map and relazy binaries: build them first.
add_dependencies(${RELAZY_TEST} relazy-map relazy)
