#include "site_trainer/commands.h"

#include "common/util/cli.h"
#include "common/util/log.h"
#include "site_trainer/pretrain_command.h"

namespace sb::site {

int main(int argc, char** argv) {
    util::init_logging();
    std::vector<cli::Subcommand> subcommands = {
        {"inspect",
         "validate a directory of BVH files: frames, fps, joints, clips or the exact error",
         inspect_command},
        {"keygen", "create this site's signing and transport keys", keygen_command},
        {"train", "train the site's style model on its BVH files (checkpoints, --resume)",
         train_command},
        {"pretrain",
         "train a base model on public motion capture of several styles (sites adapt it)",
         pretrain_command},
        {"sample", "generate motions in the model's style as BVH (a local sanity check)",
         sample_command},
        {"bench", "training timings of a preset on random data (--json: one JSON object)",
         bench_command},
        {"audit", "memorization audit before publishing: copies of training clips, membership AUC",
         audit_command},
        {"publish", "sign this site's model and upload it to the coordinator", publish_command},
    };
    return cli::dispatch("site_trainer",
                         "Trains a motion style model next to a site's private data and publishes "
                         "only its weights.",
                         argc, argv, subcommands);
}

}  // namespace sb::site
