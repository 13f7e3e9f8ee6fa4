#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "common/motion/bvh.h"
#include "common/util/json.h"
#include "coordinator/store/withdrawals.h"
#include "tests/coordinator/transfer/model_fixture.h"
#include "tests/test_support.h"

namespace fs = std::filesystem;
using sb::test::executable;
using sb::test::run_process;

namespace {

constexpr int kRows = 40;
constexpr int kShards = 4;
// Options of every transfer here, bulk or single: few steps on short motions keep it fast.
const std::vector<std::string> kOptions = {"--steps", "3", "--seed", "11"};

std::string slurp(const fs::path& path) {
    std::ifstream in(path, std::ios::binary);
    std::ostringstream text;
    text << in.rdbuf();
    return text.str();
}

// A process started in the background; wait() reaps it.
struct Background {
    pid_t pid = -1;
    fs::path out;
    fs::path err;

    sb::test::ProcessResult wait() const {
        int status = 0;
        while (::waitpid(pid, &status, 0) < 0) {
        }
        sb::test::ProcessResult result;
        if (WIFEXITED(status)) result.exit_code = WEXITSTATUS(status);
        if (WIFSIGNALED(status)) result.exit_code = 128 + WTERMSIG(status);
        result.out = slurp(out);
        result.err = slurp(err);
        return result;
    }

    // Waits until the process has stopped itself (sb_test_pausing_shard); false when it ended
    // instead.
    bool wait_stopped() const {
        int status = 0;
        while (::waitpid(pid, &status, WUNTRACED) < 0) {
        }
        return WIFSTOPPED(status);
    }
};

// A store with two styles, 40 short input motions (20 of each style) and a manifest of 40 rows:
// each motion to the other style, every fifth row with vanilla instead of the default kmcg, and
// a few rows with an explicit output name.
struct BulkFixture {
    sb::test::TempDir dir{"sbbulk"};
    fs::path store = dir / "store";
    fs::path manifest = dir / "jobs" / "manifest.csv";
    fs::path out = dir / "out";
    struct Row {
        std::string input;  // relative to the manifest's directory
        std::string from;
        std::string to;
        std::string method;  // empty: the command's default (kmcg)
        std::string output;  // the expected output file name
    };
    std::vector<Row> rows;

    BulkFixture() {
        sb::test::write_synth_walks(dir / "train_happy", "happy", 2, 1);
        sb::test::write_synth_walks(dir / "train_tired", "tired", 2, 1);
        sb::test::add_store_model(store, "happy", 1, dir / "train_happy", 1);
        sb::test::add_store_model(store, "tired", 1, dir / "train_tired", 2);
        sb::test::write_synth_walks(dir / "jobs" / "walks", "happy", kRows / 2, 21, 40);
        sb::test::write_synth_walks(dir / "jobs" / "walks", "tired", kRows / 2, 22, 40);
        std::ofstream csv(manifest);
        csv << "# restyle every walk to the other style\r\n"
            << "input, from, to, method, output\r\n";
        for (int i = 0; i < kRows; ++i) {
            char name[32];
            const bool happy = i % 2 == 0;
            std::snprintf(name, sizeof(name), "%s_%03d", happy ? "happy" : "tired", i / 2);
            Row row{"walks/" + std::string(name) + ".bvh", happy ? "happy" : "tired",
                    happy ? "tired" : "happy", i % 5 == 3 ? "vanilla" : "",
                    std::string(name) + (happy ? ".happy-to-tired.bvh" : ".tired-to-happy.bvh")};
            std::string output_column;
            if (i % 7 == 6) {
                row.output = "named, " + std::to_string(i) + ".bvh";  // needs CSV quoting
                output_column = "\"" + row.output + "\"";
            }
            csv << row.input << "," << row.from << "," << row.to << "," << row.method << ","
                << output_column << "\r\n";
            if (i == 20) csv << "\r\n# a comment between rows\r\n";
            rows.push_back(row);
        }
    }

    std::vector<std::string> shard_command(int shard) const {
        std::vector<std::string> args = {executable("coordinator").string(),
                                         "transfer",
                                         "--store",
                                         store.string(),
                                         "--batch",
                                         manifest.string(),
                                         "--out",
                                         out.string(),
                                         "--json"};
        if (shard >= 0) {
            args.push_back("--shard");
            args.push_back(std::to_string(shard) + "/" + std::to_string(kShards));
        }
        args.insert(args.end(), kOptions.begin(), kOptions.end());
        return args;
    }

    std::vector<std::string> single_command(const Row& row, const fs::path& output) const {
        std::vector<std::string> args = {executable("coordinator").string(),
                                         "transfer",
                                         "--store",
                                         store.string(),
                                         "--from",
                                         row.from,
                                         "--to",
                                         row.to,
                                         "--motion",
                                         (manifest.parent_path() / row.input).string(),
                                         "--out",
                                         output.string()};
        if (!row.method.empty()) {
            args.push_back("--method");
            args.push_back(row.method);
        }
        args.insert(args.end(), kOptions.begin(), kOptions.end());
        return args;
    }

    // The same shard run by sb_test_pausing_shard, which stops itself (SIGSTOP) after
    // `pause_after` rows.
    std::vector<std::string> pausing_shard_command(int shard, int pause_after) const {
        std::vector<std::string> args = shard_command(shard);
        args[0] = executable("sb_test_pausing_shard").string();
        args.insert(args.begin() + 1, std::to_string(pause_after));
        return args;
    }

    Background spawn(const std::vector<std::string>& args, const std::string& tag) const {
        Background b{-1, dir / (tag + ".out"), dir / (tag + ".err")};
        b.pid = sb::test::spawn_process(args, b.out, b.err);
        return b;
    }
};

sb::json::Value parse_summary(const sb::test::ProcessResult& result) {
    auto parsed = sb::json::parse(result.out);
    INFO(result.out);
    INFO(result.err);
    REQUIRE(parsed.ok());
    return *parsed;
}

int64_t count_of(const sb::json::Value& summary, const char* key) {
    const auto* value = summary.find(key);
    REQUIRE(value != nullptr);
    return value->as_int();
}

std::set<std::string> files_in(const fs::path& dir) {
    std::set<std::string> names;
    for (const auto& entry : fs::directory_iterator(dir)) names.insert(entry.path().filename());
    return names;
}

}  // namespace

TEST_CASE("bulk transfer: 4 shards, one killed and rerun, give each single transfer's bytes once",
          "[coordinator][bulk]") {
    BulkFixture f;

    // Shard 1 runs alone and is killed with SIGKILL after its second row: it stops itself there
    // (sb_test_pausing_shard), so the kill strikes at a known row, not wherever it got to.
    std::set<std::string> shard1_outputs;
    for (int i = 1; i < kRows; i += kShards) shard1_outputs.insert(f.rows[i].output);
    const Background killed = f.spawn(f.pausing_shard_command(1, 2), "killed");
    REQUIRE(killed.wait_stopped());
    ::kill(killed.pid, SIGKILL);
    const auto killed_result = killed.wait();
    INFO(killed_result.err);
    REQUIRE(killed_result.exit_code == 128 + SIGKILL);
    // Killed mid-run: its first two rows are done, the other eight are not.
    std::set<std::string> done_before;
    for (const auto& name : files_in(f.out)) {
        if (name.ends_with(".done")) done_before.insert(name.substr(0, name.size() - 5));
    }
    REQUIRE(done_before == std::set<std::string>{f.rows[1].output, f.rows[1 + kShards].output});
    REQUIRE(done_before.size() < shard1_outputs.size());
    // Whatever it left under an output's name is a whole motion (temporary files aside).
    for (const auto& name : files_in(f.out)) {
        if (!name.ends_with(".bvh")) continue;
        CHECK(shard1_outputs.contains(name));
        CHECK(sb::motion::read_bvh(f.out / name).ok());
    }

    // What a kill during a write leaves: a temporary file of one of the shard's rows (whether
    // this kill left one depends on where it struck). Its rerun removes it.
    const fs::path torn = f.out / (f.rows[kShards + 1].output + ".tmp.99999.0");
    std::ofstream(torn) << "HIERARCHY\nROOT Hips\n";

    // Shards 0 and 2 side by side; shard 3 from Slurm's array variables instead of --shard.
    const Background shard0 = f.spawn(f.shard_command(0), "shard0");
    const Background shard2 = f.spawn(f.shard_command(2), "shard2");
    const auto shard0_result = shard0.wait();
    const auto shard2_result = shard2.wait();
    ::setenv("SLURM_ARRAY_TASK_ID", "3", 1);
    ::setenv("SLURM_ARRAY_TASK_COUNT", "4", 1);
    const Background shard3 = f.spawn(f.shard_command(-1), "shard3");
    // The killed shard's rerun.
    const Background rerun1 = f.spawn(f.shard_command(1), "rerun1");
    const auto shard3_result = shard3.wait();
    ::unsetenv("SLURM_ARRAY_TASK_ID");
    ::unsetenv("SLURM_ARRAY_TASK_COUNT");
    const auto rerun1_result = rerun1.wait();

    for (const auto* result : {&shard0_result, &shard2_result, &shard3_result}) {
        INFO(result->err);
        REQUIRE(result->exit_code == 0);
        const auto summary = parse_summary(*result);
        CHECK(count_of(summary, "shards") == kShards);
        CHECK(count_of(summary, "rows") == kRows);
        CHECK(count_of(summary, "shard_rows") == kRows / kShards);
        CHECK(count_of(summary, "transferred") == kRows / kShards);
        CHECK(count_of(summary, "failed") == 0);
        // Loaded once per shard, reused by every row: two styles, two models.
        CHECK(count_of(summary, "models_loaded") == 2);
    }
    CHECK(count_of(parse_summary(shard3_result), "shard") == 3);
    {
        INFO(rerun1_result.err);
        REQUIRE(rerun1_result.exit_code == 0);
        const auto summary = parse_summary(rerun1_result);
        CHECK(count_of(summary, "shard") == 1);
        CHECK(count_of(summary, "skipped") == static_cast<int64_t>(done_before.size()));
        CHECK(count_of(summary, "transferred") ==
              static_cast<int64_t>(shard1_outputs.size() - done_before.size()));
        CHECK(count_of(summary, "failed") == 0);
    }

    CHECK_FALSE(fs::exists(torn));

    // Every output exactly once beside its marker, nothing else (no temporary files left).
    std::set<std::string> expected;
    for (const auto& row : f.rows) {
        expected.insert(row.output);
        expected.insert(row.output + ".done");
    }
    CHECK(files_in(f.out) == expected);

    // A rerun of a finished shard skips every row, loads no model and rewrites nothing.
    const auto before = fs::last_write_time(f.out / f.rows[0].output);
    const auto again = run_process(f.shard_command(0));
    INFO(again.err);
    REQUIRE(again.exit_code == 0);
    const auto again_summary = parse_summary(again);
    CHECK(count_of(again_summary, "skipped") == kRows / kShards);
    CHECK(count_of(again_summary, "transferred") == 0);
    CHECK(count_of(again_summary, "models_loaded") == 0);
    CHECK(fs::last_write_time(f.out / f.rows[0].output) == before);

    // Each output is byte for byte the single transfer of its input with the same options.
    const fs::path singles = f.dir / "singles";
    fs::create_directories(singles);
    for (size_t i = 0; i < f.rows.size(); i += 2) {
        std::vector<Background> pair;
        for (size_t j = i; j < std::min(i + 2, f.rows.size()); ++j) {
            pair.push_back(f.spawn(f.single_command(f.rows[j], singles / f.rows[j].output),
                                   "single" + std::to_string(j)));
        }
        for (const auto& single : pair) {
            const auto result = single.wait();
            INFO(result.err);
            REQUIRE(result.exit_code == 0);
        }
    }
    for (const auto& row : f.rows) {
        INFO(row.output);
        const std::string bulk = slurp(f.out / row.output);
        CHECK(!bulk.empty());
        CHECK(bulk == slurp(singles / row.output));
    }
}

TEST_CASE("bulk transfer: a row that fails is reported and the others still run, then rerun",
          "[coordinator][bulk]") {
    BulkFixture f;
    std::ofstream(f.manifest, std::ios::app) << "walks/missing.bvh,happy,tired,,\n"
                                             << "walks/happy_000.bvh,happy,jazz,,\n";
    auto args = f.shard_command(0);
    args[args.size() - 3] = "2";  // --steps 2: this test compares nothing with singles
    // Shard 0/4 holds rows 0, 4, ..., 40: row 40 is the missing input. Shard 1/4 holds row 41.
    const auto result = run_process(args);
    INFO(result.err);
    CHECK(result.exit_code == 1);
    const auto summary = parse_summary(result);
    CHECK(count_of(summary, "shard_rows") == 11);
    CHECK(count_of(summary, "transferred") == 10);
    CHECK(count_of(summary, "failed") == 1);
    const auto& results = summary.find("results")->as_array();
    REQUIRE(results.size() == 11);
    CHECK(results.back().find("status")->as_string() == "failed");
    CHECK(results.back().find("line")->as_int() == 45);
    CHECK(results.back().find("reason")->as_string().find("missing.bvh") != std::string::npos);
    CHECK(result.err.find("manifest.csv:45") != std::string::npos);

    auto shard1 = f.shard_command(1);
    shard1[shard1.size() - 3] = "2";
    const auto unknown = run_process(shard1);
    INFO(unknown.err);
    CHECK(unknown.exit_code == 1);
    const auto unknown_summary = parse_summary(unknown);
    CHECK(count_of(unknown_summary, "failed") == 1);
    CHECK(count_of(unknown_summary, "transferred") == 10);
    CHECK(unknown_summary.find("results")->as_array().back().find("reason")->as_string().find(
              "style 'jazz' not in store") != std::string::npos);

    // SIGTERM (Slurm's time limit) stops a shard after the row it is on; the rest is not run.
    // The shard stops itself after its first row (sb_test_pausing_shard); SIGTERM arrives
    // while it stands there and takes effect when it continues, before the second row.
    auto shard2 = f.pausing_shard_command(2, 1);
    shard2[shard2.size() - 3] = "2";
    const Background stopped = f.spawn(shard2, "stopped");
    REQUIRE(stopped.wait_stopped());
    ::kill(stopped.pid, SIGTERM);
    ::kill(stopped.pid, SIGCONT);
    const auto stopped_result = stopped.wait();
    INFO(stopped_result.err);
    CHECK(stopped_result.exit_code == 1);
    CHECK(stopped_result.err.find("stopped by a signal") != std::string::npos);
    const auto stopped_summary = parse_summary(stopped_result);
    CHECK(stopped_summary.find("stopped")->as_bool());
    const int64_t not_run = count_of(stopped_summary, "not_run");
    CHECK(count_of(stopped_summary, "transferred") == 1);
    CHECK(not_run == kRows / kShards - 1);
    for (const auto& row : stopped_summary.find("results")->as_array()) {
        if (row.find("status")->as_string() != "not_run") continue;
        CHECK_FALSE(fs::exists(f.out / row.find("output")->as_string()));
    }

    // The rerun transfers nothing again: the good rows are skipped, the bad one fails again.
    const auto rerun = run_process(args);
    CHECK(rerun.exit_code == 1);
    const auto rerun_summary = parse_summary(rerun);
    CHECK(count_of(rerun_summary, "skipped") == 10);
    CHECK(count_of(rerun_summary, "transferred") == 0);
    CHECK(count_of(rerun_summary, "failed") == 1);

    // Other options make other outputs: the rerun transfers its rows again.
    auto other = args;
    other[other.size() - 3] = "3";
    const auto redo = run_process(other);
    CHECK(redo.exit_code == 1);
    CHECK(count_of(parse_summary(redo), "transferred") == 10);
}

TEST_CASE("bulk transfer: a malformed manifest is refused line by line and nothing is written",
          "[coordinator][bulk]") {
    sb::test::TempDir dir("sbbulkbad");
    const fs::path manifest = dir / "bad.csv";
    std::ofstream(manifest) << "input,from,to,method\n"
                            << "a.bvh,happy,tired,kmcg\n"
                            << "b.bvh,happy,tired\n"
                            << "c.bvh,happy,tired,ddpm\n"
                            << "d.bvh,Happy!,tired,\n"
                            << "a.bvh,happy,tired,vanilla\n";
    const fs::path out = dir / "out";
    const auto result = run_process({executable("coordinator").string(), "transfer", "--store",
                                     (dir / "store").string(), "--batch", manifest.string(),
                                     "--out", out.string()});
    INFO(result.err);
    CHECK(result.exit_code == 1);
    const std::string m = manifest.string();
    CHECK(result.err.find(m + ":3: expected 4 fields (input,from,to,method), found 3") !=
          std::string::npos);
    CHECK(result.err.find(m + ":4: transfer method 'ddpm' is not one of") != std::string::npos);
    CHECK(result.err.find(m + ":5: from:") != std::string::npos);
    CHECK(result.err.find(m + ":6: output 'a.happy-to-tired.bvh' is also line 2's") !=
          std::string::npos);
    CHECK(result.err.find(":2:") == std::string::npos);
    CHECK(result.err.find("4 malformed line(s)") != std::string::npos);
    CHECK_FALSE(fs::exists(out));

    // A shard that is not I/N, and the per-row options given on the command line, are usage
    // errors.
    const auto bad_shard =
        run_process({executable("coordinator").string(), "transfer", "--store", "s", "--batch",
                     manifest.string(), "--out", out.string(), "--shard", "4/4"});
    CHECK(bad_shard.exit_code == 2);
    CHECK(bad_shard.err.find("--shard '4/4'") != std::string::npos);
    const auto with_from =
        run_process({executable("coordinator").string(), "transfer", "--store", "s", "--batch",
                     manifest.string(), "--out", out.string(), "--from", "happy"});
    CHECK(with_from.exit_code == 2);
    CHECK(with_from.err.find("manifest's 'from' column") != std::string::npos);
}

TEST_CASE("bulk transfer: withdrawn versions are not used, outputs and markers are the owner's",
          "[coordinator][bulk][files]") {
    sb::test::TempDir dir("sbbulkwd");
    const fs::path store = dir / "store";
    sb::test::write_synth_walks(dir / "train_happy", "happy", 2, 1);
    sb::test::write_synth_walks(dir / "train_tired", "tired", 2, 1);
    sb::test::add_store_model(store, "happy", 1, dir / "train_happy", 1);
    sb::test::add_store_model(store, "happy", 2, dir / "train_happy", 3);
    sb::test::add_store_model(store, "tired", 1, dir / "train_tired", 2);
    sb::test::write_synth_walks(dir / "jobs", "tired", 2, 5, 40);
    const fs::path manifest = dir / "jobs" / "manifest.csv";
    std::ofstream(manifest)
        << "input,from,to\ntired_000.bvh,tired,happy\ntired_001.bvh,tired,happy\n";
    const fs::path out = dir / "out";
    std::vector<std::string> args = {executable("coordinator").string(),
                                     "transfer",
                                     "--store",
                                     store.string(),
                                     "--batch",
                                     manifest.string(),
                                     "--out",
                                     out.string(),
                                     "--json",
                                     "--steps",
                                     "2"};
    auto target_version = [&](const std::string& output) {
        auto marker = sb::json::parse(slurp(out / (output + ".done")));
        REQUIRE(marker.ok());
        return marker->find("job")->find("to")->find("version")->as_int();
    };
    const std::vector<std::string> outputs = {"tired_000.tired-to-happy.bvh",
                                              "tired_001.tired-to-happy.bvh"};

    // Under umask 022 (the child inherits it) the restyled motions and their markers, which
    // name the inputs, are still readable by their owner alone.
    const mode_t old_mask = ::umask(022);
    const auto first = run_process(args);
    ::umask(old_mask);
    INFO(first.err);
    REQUIRE(first.exit_code == 0);
    CHECK(count_of(parse_summary(first), "transferred") == 2);
    for (const auto& output : outputs) {
        CHECK(target_version(output) == 2);  // the latest
        for (const fs::path& file : {out / output, out / (output + ".done")}) {
            INFO(file);
            CHECK((fs::status(file).permissions() & fs::perms::all) ==
                  (fs::perms::owner_read | fs::perms::owner_write));
        }
    }

    // happy 2 withdrawn: the rows done with it are transferred again with happy 1, and their
    // markers say so.
    sb::coord::Withdrawals withdrawals;
    withdrawals.withdrawn.push_back({"happy", 2, "trained on the wrong clinic's files", "t"});
    REQUIRE(sb::coord::write_withdrawals(store / "withdrawn.json", withdrawals).ok());
    const auto again = run_process(args);
    INFO(again.err);
    REQUIRE(again.exit_code == 0);
    CHECK(count_of(parse_summary(again), "transferred") == 2);
    for (const auto& output : outputs) CHECK(target_version(output) == 1);

    // Asked for by number, the withdrawn version fails every row with the operator's reason.
    auto pinned = args;
    pinned.insert(pinned.end(), {"--to-version", "2"});
    const auto refused = run_process(pinned);
    CHECK(refused.exit_code == 1);
    const auto summary = parse_summary(refused);
    CHECK(count_of(summary, "failed") == 2);
    CHECK_THAT(summary.find("results")->as_array().front().find("reason")->as_string(),
               Catch::Contains("model happy/2 is withdrawn by the operator at t: trained on the "
                               "wrong clinic's files"));

    // Every version withdrawn: nothing left to use.
    withdrawals.withdrawn.push_back({"happy", 1, "recalled", "t"});
    REQUIRE(sb::coord::write_withdrawals(store / "withdrawn.json", withdrawals).ok());
    const auto none = run_process(args);
    CHECK(none.exit_code == 1);
    CHECK_THAT(parse_summary(none).find("results")->as_array().front().find("reason")->as_string(),
               Catch::Contains("no version of style 'happy' in store"));
}
