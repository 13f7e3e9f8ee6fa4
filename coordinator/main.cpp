// coordinator: registry, server and style transfer. Never reads raw training data.
#include "common/util/heap.h"
#include "coordinator/commands/commands.h"

int main(int argc, char** argv) {
    sb::util::configure_heap_for_tensors();  // tensors reuse freed memory (heap.h)
    return sb::coord::main(argc, argv);
}
