#pragma once

#include <string>
#include <vector>

// The coordinator subcommands. Each takes the words after its name and returns an exit code
// (0 ok, 1 runtime error, 2 usage error); see sb::cli.
namespace sb::coord {

int main(int argc, char** argv);

// Federation (issue 5).
int init_command(const std::vector<std::string>& args);
int sites_add_command(const std::vector<std::string>& args);
int sites_list_command(const std::vector<std::string>& args);
int sites_revoke_command(const std::vector<std::string>& args);
int styles_assign_command(const std::vector<std::string>& args);
int models_command(const std::vector<std::string>& args);
// Security (issue 15): models withdraw --store DIR --style S --version V --reason TEXT.
int models_withdraw_command(const std::vector<std::string>& args);
int audit_verify_command(const std::vector<std::string>& args);
int audit_report_command(const std::vector<std::string>& args);
int audit_repair_command(const std::vector<std::string>& args);
// audit head --connect ... --key FILE --coordinator-key FILE --out FILE: save the signed head.
int audit_head_command(const std::vector<std::string>& args);
int serve_command(const std::vector<std::string>& args);
// Transfer (issue 4): transfer --store DIR --from A --to B --motion IN --out OUT [...].
int transfer_command(const std::vector<std::string>& args);
// Scale-out (issue 16): worker --connect tcp://HOST:PORT --key FILE --coordinator-key FILE.
int worker_command(const std::vector<std::string>& args);

}  // namespace sb::coord
