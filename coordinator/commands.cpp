#include "coordinator/commands.h"

#include "common/util/cli.h"
#include "common/util/log.h"

namespace sb::coord {

int main(int argc, char** argv) {
    util::init_logging();
    std::vector<cli::Subcommand> subcommands = {
    };
    return cli::dispatch("coordinator",
                         "Stores verified style models and transfers motions between styles; "
                         "never receives raw motion.",
                         argc, argv, subcommands);
}

}  // namespace sb::coord
