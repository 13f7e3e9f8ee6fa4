#include <iostream>

#include "common/net/protocol.h"
#include "common/util/cli.h"
#include "common/util/digest.h"
#include "common/util/json.h"
#include "common/util/names.h"
#include "coordinator/commands/commands.h"
#include "coordinator/store/registry.h"
#include "coordinator/store/sites.h"
#include "coordinator/store/store.h"
#include "coordinator/store/withdrawals.h"

namespace sb::coord {

// ---- sites add -------------------------------------------------------------------------------

Status SitesAddOptions::validate() const {
    SB_RETURN_IF_ERROR(role_from_name(role).status());
    return util::check_name(name, "--name");
}

Result<SitesAddReport> run_sites_add(const SitesAddOptions& options) {
    SB_RETURN_IF_ERROR(options.validate());
    SB_ASSIGN_OR_RETURN(StorePaths paths, open_store(options.store));
    SB_ASSIGN_OR_RETURN(net::PublicIdentity keys, net::read_public_identity(options.pub));
    SB_ASSIGN_OR_RETURN(Role role, role_from_name(options.role));
    SB_ASSIGN_OR_RETURN(SiteEntry entry, add_site(paths.sites(), options.name, role, keys));
    json::Object detail;
    detail["name"] = options.name;
    detail["role"] = options.role;
    detail["fingerprint"] = net::fingerprint(keys);
    SB_RETURN_IF_ERROR(record_operator_action(
        paths, "sites-add", "registered " + options.role + " '" + options.name + "'", detail));
    return SitesAddReport{std::move(entry), net::fingerprint(keys)};
}

void print(const SitesAddReport& report, std::ostream& out) {
    out << "added " << role_name(report.entry.role) << " '" << report.entry.name << "'\n"
        << "fingerprint: " << report.fingerprint << "\n";
}

int sites_add_command(const std::vector<std::string>& args) {
    SitesAddOptions options;
    std::string store;
    std::string pub;
    cli::Command command(
        "coordinator sites add --store DIR --name NAME --pub FILE [--role site|client|worker]",
        "Registers a peer's public key. Compare the printed fingerprint with the one the peer's "
        "keygen printed, out of band, before trusting it. A site may publish its own styles; a "
        "client may request transfers; a worker runs the transfers the coordinator hands it "
        "(`coordinator worker`).");
    command.add_string("--store", "DIR", "coordinator store", &store, true)
        .add_string("--name", "NAME",
                    "peer name: 1-64 of a-z 0-9 _ - (it names the peer in "
                    "the audit log and owns its styles)",
                    &options.name, true)
        .add_string("--pub", "FILE", "the peer's site.pub from `site_trainer keygen`", &pub, true)
        .add_string("--role", "ROLE",
                    "site (publishes), client (transfers) or worker (runs "
                    "transfers); default site",
                    &options.role);
    return cli::run(
        "coordinator", command, args, [&]() { return options.validate(); },
        [&]() -> Status {
            options.store = store;
            options.pub = pub;
            SB_ASSIGN_OR_RETURN(SitesAddReport report, run_sites_add(options));
            print(report);
            return {};
        });
}

// ---- sites list ------------------------------------------------------------------------------

Result<SitesListReport> run_sites_list(const SitesListOptions& options) {
    SB_ASSIGN_OR_RETURN(StorePaths paths, open_store(options.store));
    SB_ASSIGN_OR_RETURN(SiteList list, read_site_list(paths.sites()));
    SB_ASSIGN_OR_RETURN(StyleAssignments assigned, read_style_assignments(paths.styles()));
    return SitesListReport{std::move(list), std::move(assigned)};
}

void print(const SitesListReport& report, bool json, std::ostream& out) {
    if (json) {
        json::Array items;
        for (const SiteEntry& s : report.list.sites) {
            json::Object o;
            o["name"] = s.name;
            o["role"] = std::string(role_name(s.role));
            o["fingerprint"] = net::fingerprint(s.keys);
            o["curve_public"] = s.keys.curve_public;
            o["ed25519_public"] = util::to_hex(s.keys.signing_key);
            o["added"] = s.added;
            o["revoked"] = s.revoked;
            o["revoked_at"] = s.revoked_at;
            json::Array styles;
            for (const auto& [style, site] : report.assigned.assigned) {
                if (site == s.name) styles.push_back(style);
            }
            o["assigned_styles"] = std::move(styles);
            items.push_back(std::move(o));
        }
        json::Object all;
        all["sites"] = std::move(items);
        out << json::dump_pretty(all);
        return;
    }
    if (report.list.sites.empty()) out << "no sites or clients registered\n";
    for (const SiteEntry& s : report.list.sites) {
        out << s.name << "  " << role_name(s.role) << "  "
            << (s.revoked ? "REVOKED " + s.revoked_at : "active since " + s.added) << "\n"
            << "    fingerprint " << net::fingerprint(s.keys) << "\n";
    }
}

int sites_list_command(const std::vector<std::string>& args) {
    std::string store;
    bool as_json = false;
    cli::Command command("coordinator sites list --store DIR [--json]",
                         "Lists registered sites and clients with their key fingerprints.");
    command.add_string("--store", "DIR", "coordinator store", &store, true)
        .add_flag("--json", "print JSON", &as_json);
    return cli::run("coordinator", command, args, nullptr, [&]() -> Status {
        SB_ASSIGN_OR_RETURN(SitesListReport report, run_sites_list({store}));
        print(report, as_json);
        return {};
    });
}

// ---- sites revoke ----------------------------------------------------------------------------

Result<SitesRevokeReport> run_sites_revoke(const SitesRevokeOptions& options) {
    SB_ASSIGN_OR_RETURN(StorePaths paths, open_store(options.store));
    SB_ASSIGN_OR_RETURN(SiteEntry entry, revoke_site(paths.sites(), options.name));
    json::Object detail;
    detail["name"] = options.name;
    detail["fingerprint"] = net::fingerprint(entry.keys);
    SB_RETURN_IF_ERROR(
        record_operator_action(paths, "sites-revoke", "revoked '" + options.name + "'", detail));
    return SitesRevokeReport{std::move(entry)};
}

void print(const SitesRevokeReport& report, std::ostream& out) {
    out << "revoked " << role_name(report.entry.role) << " '" << report.entry.name << "' at "
        << report.entry.revoked_at << "\n";
}

int sites_revoke_command(const std::vector<std::string>& args) {
    std::string store;
    SitesRevokeOptions options;
    cli::Command command("coordinator sites revoke --store DIR --name NAME",
                         "Revokes a site or client: its next message is refused, also on an open "
                         "connection, and it cannot connect again. A site's published models are "
                         "withdrawn from listings and transfers (they stay on disk).");
    command.add_string("--store", "DIR", "coordinator store", &store, true)
        .add_string("--name", "NAME", "the site or client to revoke", &options.name, true);
    return cli::run("coordinator", command, args, nullptr, [&]() -> Status {
        options.store = store;
        SB_ASSIGN_OR_RETURN(SitesRevokeReport report, run_sites_revoke(options));
        print(report);
        return {};
    });
}

// ---- styles assign ---------------------------------------------------------------------------

Status StylesAssignOptions::validate() const { return util::check_name(style, "--style"); }

Result<StylesAssignReport> run_styles_assign(const StylesAssignOptions& options) {
    SB_RETURN_IF_ERROR(options.validate());
    SB_ASSIGN_OR_RETURN(StorePaths paths, open_store(options.store));
    SB_ASSIGN_OR_RETURN(SiteList list, read_site_list(paths.sites()));
    const std::string& site = options.site;
    const SiteEntry* entry = list.find_name(site);
    if (entry == nullptr || entry->role != Role::kSite) {
        return Status::not_found("no site named " + net::quote_untrusted(site) +
                                 " with the role site (see `coordinator sites list`)");
    }
    if (entry->revoked) return Status::invalid_argument("'" + site + "' is revoked");
    SB_ASSIGN_OR_RETURN(FileLock lock, FileLock::acquire(paths.styles()));
    SB_ASSIGN_OR_RETURN(StyleAssignments styles, read_style_assignments(paths.styles()));
    StylesAssignReport report{options.style, site, ""};
    if (styles.assigned.count(options.style)) report.previous = styles.assigned[options.style];
    styles.assigned[options.style] = site;
    SB_RETURN_IF_ERROR(write_style_assignments(paths.styles(), styles));
    json::Object detail;
    detail["style"] = options.style;
    detail["site"] = site;
    detail["previous"] = report.previous;
    SB_RETURN_IF_ERROR(
        record_operator_action(paths, "styles-assign",
                               "style '" + options.style + "' assigned to '" + site + "'", detail));
    return report;
}

void print(const StylesAssignReport& report, std::ostream& out) {
    out << "style '" << report.style << "' now belongs to '" << report.site << "'\n";
}

int styles_assign_command(const std::vector<std::string>& args) {
    std::string store;
    StylesAssignOptions options;
    cli::Command command(
        "coordinator styles assign --store DIR --style STYLE --site NAME",
        "Gives a style to a site. Without an assignment the first site to publish a style owns "
        "it. Assigning a style that already has models moves its future versions to the new "
        "site; its earlier versions stay.");
    command.add_string("--store", "DIR", "coordinator store", &store, true)
        .add_string("--style", "STYLE", "the style name", &options.style, true)
        .add_string("--site", "NAME", "a registered site (role site)", &options.site, true);
    return cli::run(
        "coordinator", command, args, [&]() { return options.validate(); },
        [&]() -> Status {
            options.store = store;
            SB_ASSIGN_OR_RETURN(StylesAssignReport report, run_styles_assign(options));
            print(report);
            return {};
        });
}

// ---- models ----------------------------------------------------------------------------------

Result<ModelsReport> run_models(const ModelsOptions& options) {
    SB_ASSIGN_OR_RETURN(StorePaths paths, open_store(options.store));
    SB_ASSIGN_OR_RETURN(std::vector<RegistryEntry> entries, Registry(paths.models()).scan());
    return ModelsReport{paths.models(), std::move(entries)};
}

void print(const ModelsReport& report, bool json, std::ostream& out) {
    const Registry registry(report.models_dir);
    if (json) {
        json::Array items;
        for (const RegistryEntry& e : report.entries) {
            json::Value v = net::model_info_to_json(e.info());
            v["accepted_at"] = e.accepted_at;
            v["dir"] = registry.version_dir(e.style, e.version).string();
            items.push_back(std::move(v));
        }
        json::Object all;
        all["models"] = std::move(items);
        out << json::dump_pretty(all);
        return;
    }
    if (report.entries.empty()) out << "no models in " << report.models_dir.string() << "\n";
    for (const RegistryEntry& e : report.entries) {
        out << e.style << "/" << e.version << "  from " << e.site << "  accepted " << e.accepted_at
            << "  weights " << e.weights_bytes << " bytes sha256 " << e.weights_sha256;
        if (e.kind == "base") out << "  base (digest " << e.base_sha256.substr(0, 16) << ")";
        if (e.kind == "adapter") {
            out << "  adapter of base " << e.base << " (digest " << e.base_sha256.substr(0, 16)
                << ")";
        }
        out << "\n";
    }
}

int models_command(const std::vector<std::string>& args) {
    std::string store;
    bool as_json = false;
    cli::Command command("coordinator models --store DIR [--json]",
                         "Lists the registry: styles, versions, publishing sites, digests.");
    command.add_string("--store", "DIR", "coordinator store", &store, true)
        .add_flag("--json", "print JSON", &as_json);
    return cli::run("coordinator", command, args, nullptr, [&]() -> Status {
        SB_ASSIGN_OR_RETURN(ModelsReport report, run_models({store}));
        print(report, as_json);
        return {};
    });
}

// ---- models withdraw -------------------------------------------------------------------------

Status ModelsWithdrawOptions::validate() const {
    if (version < 1) return Status::invalid_argument("--version V is required (1, 2, ...)");
    return {};
}

Result<Withdrawal> run_models_withdraw(const ModelsWithdrawOptions& options) {
    SB_RETURN_IF_ERROR(options.validate());
    SB_ASSIGN_OR_RETURN(StorePaths paths, open_store(options.store));
    return withdraw_model(paths, options.style, options.version, options.reason);
}

void print(const Withdrawal& report, std::ostream& out) {
    out << "withdrew " << report.style << "/" << report.version << " at " << report.time << "\n";
}

int models_withdraw_command(const std::vector<std::string>& args) {
    std::string store;
    ModelsWithdrawOptions options;
    cli::Command command(
        "coordinator models withdraw --store DIR --style STYLE --version V --reason TEXT",
        "Withdraws one model version: it leaves listings, its transfers are refused with the "
        "reason (also by a running serve, at the next request), and its number is never given "
        "again. Recorded in the audit log. Revoking a site withdraws all its versions.");
    command.add_string("--store", "DIR", "coordinator store", &store, true)
        .add_string("--style", "STYLE", "the model's style", &options.style, true)
        .add_int("--version", "V", "the version to withdraw", &options.version, int64_t{1},
                 INT64_MAX)
        .add_string("--reason", "TEXT", "why (shown to clients whose transfers are refused)",
                    &options.reason, true);
    return cli::run(
        "coordinator", command, args, [&]() { return options.validate(); },
        [&]() -> Status {
            options.store = store;
            SB_ASSIGN_OR_RETURN(Withdrawal withdrawal, run_models_withdraw(options));
            print(withdrawal);
            return {};
        });
}

}  // namespace sb::coord
