#include <iostream>

#include "common/net/protocol.h"
#include "common/util/cli.h"
#include "common/util/digest.h"
#include "common/util/json.h"
#include "coordinator/commands/commands.h"
#include "coordinator/store/registry.h"
#include "coordinator/store/sites.h"
#include "coordinator/store/store.h"
#include "coordinator/store/withdrawals.h"

namespace sb::coord {

int sites_add_command(const std::vector<std::string>& args) {
    std::string store;
    std::string name;
    std::string pub;
    std::string role = "site";
    cli::Command command(
        "coordinator sites add --store DIR --name NAME --pub FILE [--role site|client|worker]",
        "Registers a peer's public key. Compare the printed fingerprint with the one the peer's "
        "keygen printed, out of band, before trusting it. A site may publish its own styles; a "
        "client may request transfers; a worker runs the transfers the coordinator hands it "
        "(`coordinator worker`).");
    command.add_string("--store", "DIR", "coordinator store", &store, true)
        .add_string("--name", "NAME", "peer name: 1-64 of a-z 0-9 _ - (it names the peer in "
                                      "the audit log and owns its styles)", &name, true)
        .add_string("--pub", "FILE", "the peer's site.pub from `site_trainer keygen`", &pub, true)
        .add_string("--role", "ROLE", "site (publishes), client (transfers) or worker (runs "
                                      "transfers); default site", &role);
    return cli::run(
        "coordinator", command, args,
        [&]() -> Status {
            SB_RETURN_IF_ERROR(role_from_name(role).status());
            if (!net::is_valid_name(name)) {
                return Status::invalid_argument("--name " + net::quote_untrusted(name) +
                                                ": use 1-64 of a-z 0-9 _ -, starting with a "
                                                "letter or digit");
            }
            return {};
        },
        [&]() -> Status {
            SB_ASSIGN_OR_RETURN(StorePaths paths, open_store(store));
            SB_ASSIGN_OR_RETURN(net::PublicIdentity keys, net::read_public_identity(pub));
            SB_ASSIGN_OR_RETURN(Role parsed_role, role_from_name(role));
            SB_ASSIGN_OR_RETURN(SiteEntry entry, add_site(paths.sites(), name, parsed_role, keys));
            json::Object detail;
            detail["name"] = name;
            detail["role"] = role;
            detail["fingerprint"] = net::fingerprint(keys);
            SB_RETURN_IF_ERROR(record_operator_action(paths, "sites-add",
                                                      "registered " + role + " '" + name + "'",
                                                      detail));
            std::cout << "added " << role << " '" << entry.name << "'\n"
                      << "fingerprint: " << net::fingerprint(keys) << "\n";
            return {};
        });
}

int sites_list_command(const std::vector<std::string>& args) {
    std::string store;
    bool as_json = false;
    cli::Command command("coordinator sites list --store DIR [--json]",
                         "Lists registered sites and clients with their key fingerprints.");
    command.add_string("--store", "DIR", "coordinator store", &store, true)
        .add_flag("--json", "print JSON", &as_json);
    return cli::run("coordinator", command, args, nullptr, [&]() -> Status {
        SB_ASSIGN_OR_RETURN(StorePaths paths, open_store(store));
        SB_ASSIGN_OR_RETURN(SiteList list, read_site_list(paths.sites()));
        SB_ASSIGN_OR_RETURN(StyleAssignments assigned, read_style_assignments(paths.styles()));
        if (as_json) {
            json::Array items;
            for (const SiteEntry& s : list.sites) {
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
                for (const auto& [style, site] : assigned.assigned) {
                    if (site == s.name) styles.push_back(style);
                }
                o["assigned_styles"] = std::move(styles);
                items.push_back(std::move(o));
            }
            json::Object out;
            out["sites"] = std::move(items);
            std::cout << json::dump_pretty(out);
            return {};
        }
        if (list.sites.empty()) std::cout << "no sites or clients registered\n";
        for (const SiteEntry& s : list.sites) {
            std::cout << s.name << "  " << role_name(s.role) << "  "
                      << (s.revoked ? "REVOKED " + s.revoked_at : "active since " + s.added) << "\n"
                      << "    fingerprint " << net::fingerprint(s.keys) << "\n";
        }
        return {};
    });
}

int sites_revoke_command(const std::vector<std::string>& args) {
    std::string store;
    std::string name;
    cli::Command command("coordinator sites revoke --store DIR --name NAME",
                         "Revokes a site or client: its next message is refused, also on an open "
                         "connection, and it cannot connect again. A site's published models are "
                         "withdrawn from listings and transfers (they stay on disk).");
    command.add_string("--store", "DIR", "coordinator store", &store, true)
        .add_string("--name", "NAME", "the site or client to revoke", &name, true);
    return cli::run("coordinator", command, args, nullptr, [&]() -> Status {
        SB_ASSIGN_OR_RETURN(StorePaths paths, open_store(store));
        SB_ASSIGN_OR_RETURN(SiteEntry entry, revoke_site(paths.sites(), name));
        json::Object detail;
        detail["name"] = name;
        detail["fingerprint"] = net::fingerprint(entry.keys);
        SB_RETURN_IF_ERROR(
            record_operator_action(paths, "sites-revoke", "revoked '" + name + "'", detail));
        std::cout << "revoked " << role_name(entry.role) << " '" << name << "' at "
                  << entry.revoked_at << "\n";
        return {};
    });
}

int styles_assign_command(const std::vector<std::string>& args) {
    std::string store;
    std::string style;
    std::string site;
    cli::Command command(
        "coordinator styles assign --store DIR --style STYLE --site NAME",
        "Gives a style to a site. Without an assignment the first site to publish a style owns "
        "it. Assigning a style that already has models moves its future versions to the new "
        "site; its earlier versions stay.");
    command.add_string("--store", "DIR", "coordinator store", &store, true)
        .add_string("--style", "STYLE", "the style name", &style, true)
        .add_string("--site", "NAME", "a registered site (role site)", &site, true);
    return cli::run(
        "coordinator", command, args,
        [&]() -> Status {
            if (!net::is_valid_name(style)) {
                return Status::invalid_argument("--style " + net::quote_untrusted(style) +
                                                ": use 1-64 of a-z 0-9 _ -");
            }
            return {};
        },
        [&]() -> Status {
            SB_ASSIGN_OR_RETURN(StorePaths paths, open_store(store));
            SB_ASSIGN_OR_RETURN(SiteList list, read_site_list(paths.sites()));
            const SiteEntry* entry = list.find_name(site);
            if (entry == nullptr || entry->role != Role::kSite) {
                return Status::not_found("no site named " + net::quote_untrusted(site) +
                                         " with the role site (see `coordinator sites list`)");
            }
            if (entry->revoked) return Status::invalid_argument("'" + site + "' is revoked");
            SB_ASSIGN_OR_RETURN(FileLock lock, FileLock::acquire(paths.styles()));
            SB_ASSIGN_OR_RETURN(StyleAssignments styles, read_style_assignments(paths.styles()));
            std::string previous = styles.assigned.count(style) ? styles.assigned[style] : "";
            styles.assigned[style] = site;
            SB_RETURN_IF_ERROR(write_style_assignments(paths.styles(), styles));
            json::Object detail;
            detail["style"] = style;
            detail["site"] = site;
            detail["previous"] = previous;
            SB_RETURN_IF_ERROR(record_operator_action(
                paths, "styles-assign", "style '" + style + "' assigned to '" + site + "'", detail));
            std::cout << "style '" << style << "' now belongs to '" << site << "'\n";
            return {};
        });
}

int models_command(const std::vector<std::string>& args) {
    std::string store;
    bool as_json = false;
    cli::Command command("coordinator models --store DIR [--json]",
                         "Lists the registry: styles, versions, publishing sites, digests.");
    command.add_string("--store", "DIR", "coordinator store", &store, true)
        .add_flag("--json", "print JSON", &as_json);
    return cli::run("coordinator", command, args, nullptr, [&]() -> Status {
        SB_ASSIGN_OR_RETURN(StorePaths paths, open_store(store));
        Registry registry(paths.models());
        SB_ASSIGN_OR_RETURN(std::vector<RegistryEntry> entries, registry.scan());
        if (as_json) {
            json::Array items;
            for (const RegistryEntry& e : entries) {
                json::Value v = net::model_info_to_json(e.info());
                v["accepted_at"] = e.accepted_at;
                v["dir"] = registry.version_dir(e.style, e.version).string();
                items.push_back(std::move(v));
            }
            json::Object out;
            out["models"] = std::move(items);
            std::cout << json::dump_pretty(out);
            return {};
        }
        if (entries.empty()) std::cout << "no models in " << paths.models().string() << "\n";
        for (const RegistryEntry& e : entries) {
            std::cout << e.style << "/" << e.version << "  from " << e.site << "  accepted "
                      << e.accepted_at << "  weights " << e.weights_bytes << " bytes sha256 "
                      << e.weights_sha256 << "\n";
        }
        return {};
    });
}

}  // namespace sb::coord

namespace sb::coord {

int models_withdraw_command(const std::vector<std::string>& args) {
    std::string store;
    std::string style;
    int64_t version = 0;
    std::string reason;
    cli::Command command(
        "coordinator models withdraw --store DIR --style STYLE --version V --reason TEXT",
        "Withdraws one model version: it leaves listings, its transfers are refused with the "
        "reason (also by a running serve, at the next request), and its number is never given "
        "again. Recorded in the audit log. Revoking a site withdraws all its versions.");
    command.add_string("--store", "DIR", "coordinator store", &store, true)
        .add_string("--style", "STYLE", "the model's style", &style, true)
        .add_int("--version", "V", "the version to withdraw", &version, int64_t{1}, INT64_MAX)
        .add_string("--reason", "TEXT", "why (shown to clients whose transfers are refused)",
                    &reason, true);
    auto check = [&]() -> Status {
        if (version < 1) return Status::invalid_argument("--version V is required (1, 2, ...)");
        return {};
    };
    return cli::run("coordinator", command, args, check, [&]() -> Status {
        SB_ASSIGN_OR_RETURN(StorePaths paths, open_store(store));
        SB_ASSIGN_OR_RETURN(Withdrawal w, withdraw_model(paths, style, version, reason));
        std::cout << "withdrew " << w.style << "/" << w.version << " at " << w.time << "\n";
        return {};
    });
}

}  // namespace sb::coord
