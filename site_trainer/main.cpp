// site_trainer: runs at a site, next to the private motion data. Thin: all work is in sb_site.
#include "common/util/heap.h"
#include "site_trainer/commands.h"

int main(int argc, char** argv) {
    sb::util::configure_heap_for_tensors();  // tensors reuse freed memory (heap.h)
    return sb::site::main(argc, argv);
}
