#include "coordinator/store/audit_report.h"

#include <map>
#include <sstream>

namespace sb::coord {

namespace {

std::string detail_string(const audit::Record& r, const char* key) {
    auto it = r.entry.detail.find(key);
    if (it == r.entry.detail.end()) return "";
    if (it->second.is_string()) return it->second.as_string();
    if (it->second.is_int()) return std::to_string(it->second.as_int());
    return "";
}

}  // namespace

json::Value audit_report(const std::vector<audit::Record>& records) {
    json::Object sites;
    json::Object clients;
    json::Object workers;
    json::Array transfers;  // who ran each transfer: the coordinator or a worker
    json::Array refused_connections;
    json::Object malformed;
    json::Array operator_actions;
    std::map<std::string, int64_t> other;
    std::string first_time;
    std::string last_time;

    auto site_object = [&](const std::string& name) -> json::Object& {
        json::Value& v = sites[name];
        if (!v.is_object()) {
            json::Object o;
            o["accepted"] = json::Array{};
            o["refused"] = json::Array{};
            o["upload_bytes"] = int64_t{0};
            o["messages"] = int64_t{0};
            v = std::move(o);
        }
        return v.as_object();
    };
    auto client_object = [&](const std::string& name) -> json::Object& {
        json::Value& v = clients[name];
        if (!v.is_object()) {
            json::Object o;
            o["transfers_accepted"] = int64_t{0};
            o["transfers_refused"] = json::Array{};
            o["motions_sent"] = int64_t{0};
            o["motion_bytes_sent"] = int64_t{0};
            o["transfers_failed"] = int64_t{0};
            v = std::move(o);
        }
        return v.as_object();
    };
    auto worker_object = [&](const std::string& name) -> json::Object& {
        json::Value& v = workers[name];
        if (!v.is_object()) {
            json::Object o;
            for (const char* key : {"ready", "jobs_sent", "replies", "lost", "model_chunks",
                                    "model_bytes", "refused", "checks_passed", "checks_failed"}) {
                o[key] = int64_t{0};
            }
            v = std::move(o);
        }
        return v.as_object();
    };
    auto bump = [](json::Object& o, const char* key, int64_t by) { o[key] = o[key].as_int() + by; };

    for (const audit::Record& r : records) {
        if (first_time.empty()) first_time = r.time;
        last_time = r.time;
        const audit::Entry& e = r.entry;
        if (e.kind == "publish-commit") {
            json::Object& s = site_object(e.peer);
            json::Object item;
            item["seq"] = r.seq;
            item["time"] = r.time;
            item["style"] = detail_string(r, "style");
            if (e.decision == "accepted") {
                item["version"] = detail_string(r, "version");
                item["weights_sha256"] = detail_string(r, "weights_sha256");
                const std::string epsilon = detail_string(r, "dp_epsilon");
                item["dp_epsilon"] = epsilon.empty() ? std::string("none") : epsilon;
                const std::string audit_verdict = detail_string(r, "audit");
                item["audit"] = audit_verdict.empty() ? std::string("none") : audit_verdict;
                // Bases and adapters: which base an adapter belongs to, by content digest.
                const std::string kind = detail_string(r, "kind");
                item["kind"] = kind.empty() ? std::string("style") : kind;
                if (!kind.empty()) {
                    item["base_sha256"] = detail_string(r, "base_sha256");
                    if (kind == "adapter") item["base"] = detail_string(r, "base");
                }
                s["accepted"].as_array().push_back(std::move(item));
            } else {
                item["reason"] = e.reason;
                s["refused"].as_array().push_back(std::move(item));
            }
            bump(s, "messages", 1);
        } else if (e.kind == "publish-begin" || e.kind == "publish-chunk") {
            json::Object& s = site_object(e.peer);
            bump(s, "messages", 1);
            if (e.kind == "publish-chunk" && e.decision == "accepted") {
                bump(s, "upload_bytes", static_cast<int64_t>(e.size));
            }
            if (e.decision == "refused") {
                json::Object item;
                item["seq"] = r.seq;
                item["time"] = r.time;
                item["style"] = detail_string(r, "style");
                item["reason"] = e.kind + ": " + e.reason;
                s["refused"].as_array().push_back(std::move(item));
            }
        } else if (e.kind == "transfer") {
            json::Object& c = client_object(e.peer);
            if (e.decision == "accepted") {
                bump(c, "transfers_accepted", 1);
            } else {
                json::Object item;
                item["seq"] = r.seq;
                item["time"] = r.time;
                item["from"] = detail_string(r, "from");
                item["to"] = detail_string(r, "to");
                item["reason"] = e.reason;
                c["transfers_refused"].as_array().push_back(std::move(item));
            }
        } else if (e.kind == "worker-ready" || e.kind == "worker-request" ||
                   e.kind == "worker-reply" || e.kind == "worker-lost" || e.kind == "model-fetch" ||
                   e.kind == "worker-check") {
            json::Object& w = worker_object(e.peer);
            if (e.decision == "refused") {
                bump(w, "refused", 1);
            } else if (e.kind == "worker-ready") {
                bump(w, "ready", 1);
            } else if (e.kind == "worker-request") {
                bump(w, "jobs_sent", 1);
            } else if (e.kind == "worker-reply") {
                bump(w, "replies", 1);
            } else if (e.kind == "worker-lost") {
                bump(w, "lost", 1);
            } else if (e.kind == "worker-check") {
                bump(w, e.decision == "accepted" ? "checks_passed" : "checks_failed", 1);
            } else {
                bump(w, "model_chunks", 1);
                bump(w, "model_bytes", static_cast<int64_t>(e.size));
            }
        } else if (e.kind == "transfer-reply") {
            json::Object item;
            item["seq"] = r.seq;
            item["client"] = e.peer;
            item["request_seq"] = detail_string(r, "request_seq");
            item["from"] = detail_string(r, "from");
            item["to"] = detail_string(r, "to");
            item["decision"] = e.decision;
            const std::string worker = detail_string(r, "worker");
            item["ran_on"] = worker.empty() ? std::string("coordinator") : "worker " + worker;
            transfers.push_back(std::move(item));
            json::Object& c = client_object(e.peer);
            if (e.decision == "sent") {
                bump(c, "motions_sent", 1);
                bump(c, "motion_bytes_sent", static_cast<int64_t>(e.size));
            } else {
                bump(c, "transfers_failed", 1);
            }
        } else if (e.kind == "connect") {
            json::Object item;
            item["seq"] = r.seq;
            item["time"] = r.time;
            item["reason"] = e.reason;
            if (e.detail.count("refused") != 0) {
                // A summary of the handshakes refused in an interval.
                for (const char* key : {"refused", "addresses", "reasons", "keys", "interval_s"}) {
                    auto it = e.detail.find(key);
                    if (it != e.detail.end()) item[key] = it->second;
                }
            } else {
                item["curve_public"] = detail_string(r, "curve_public");
                item["address"] = detail_string(r, "address");
            }
            refused_connections.push_back(std::move(item));
        } else if (e.kind == "malformed") {
            json::Value& v = malformed[e.peer];
            if (!v.is_int()) v = int64_t{0};
            v = v.as_int() + 1;
        } else if (e.kind == "requests") {
            // A key's requests counted over an interval (server/request_tally.h): malformed ones
            // join the malformed, the rest count under "other" as records one by one would.
            for (const auto& [outcome, decision] :
                 {std::make_pair("accepted", "accepted"), std::make_pair("refused", "refused"),
                  std::make_pair("rate_limited", "rate-limited")}) {
                auto counts = e.detail.find(outcome);
                if (counts == e.detail.end() || !counts->second.is_object()) continue;
                for (const auto& [kind, count] : counts->second.as_object()) {
                    if (!count.is_int()) continue;
                    if (kind == "malformed") {
                        json::Value& v = malformed[e.peer];
                        if (!v.is_int()) v = int64_t{0};
                        v = v.as_int() + count.as_int();
                    } else {
                        other[e.peer + " " + kind + " " + decision] += count.as_int();
                    }
                }
            }
        } else if (e.peer == "operator" || e.kind == "audit-repair" ||
                   e.kind == "registry-recovered") {
            json::Object item;
            item["seq"] = r.seq;
            item["time"] = r.time;
            item["kind"] = e.kind;
            item["reason"] = e.reason;
            item["detail"] = e.detail;
            operator_actions.push_back(std::move(item));
        } else {
            ++other[e.peer + " " + e.kind + " " + e.decision];
        }
    }
    json::Object other_object;
    for (const auto& [key, count] : other) other_object[key] = count;
    json::Object report;
    report["records"] = static_cast<int64_t>(records.size());
    report["first"] = first_time;
    report["last"] = last_time;
    report["sites"] = std::move(sites);
    report["clients"] = std::move(clients);
    report["workers"] = std::move(workers);
    report["transfers"] = std::move(transfers);
    report["refused_connections"] = std::move(refused_connections);
    report["malformed"] = std::move(malformed);
    report["operator"] = std::move(operator_actions);
    report["other"] = std::move(other_object);
    return report;
}

std::string audit_report_text(const json::Value& report) {
    std::ostringstream out;
    const json::Object& r = report.as_object();
    out << "audit log: " << r.at("records").as_int() << " records";
    if (r.at("records").as_int() > 0) {
        out << " from " << r.at("first").as_string() << " to " << r.at("last").as_string();
    }
    out << "\n\nsites (inbound: model bundles only)\n";
    if (r.at("sites").as_object().empty()) out << "  none\n";
    for (const auto& [name, value] : r.at("sites").as_object()) {
        const json::Object& s = value.as_object();
        out << "  " << name << ": " << s.at("accepted").as_array().size() << " bundle(s) accepted, "
            << s.at("refused").as_array().size() << " refused, " << s.at("upload_bytes").as_int()
            << " upload bytes in " << s.at("messages").as_int() << " publish messages\n";
        for (const json::Value& a : s.at("accepted").as_array()) {
            const json::Object& o = a.as_object();
            std::string kind;
            if (o.count("kind") && o.at("kind").as_string() == "base") {
                kind = "base " + o.at("base_sha256").as_string().substr(0, 16) + "..., ";
            } else if (o.count("kind") && o.at("kind").as_string() == "adapter") {
                kind = "adapter of base " + o.at("base").as_string() + " " +
                       o.at("base_sha256").as_string().substr(0, 16) + "..., ";
            }
            out << "    accepted " << o.at("style").as_string() << "/"
                << o.at("version").as_string() << " (" << kind << "record " << o.at("seq").as_int()
                << ", " << o.at("time").as_string() << ", weights "
                << o.at("weights_sha256").as_string().substr(0, 16) << "..., DP epsilon "
                << o.at("dp_epsilon").as_string() << ", audit " << o.at("audit").as_string()
                << ")\n";
        }
        for (const json::Value& a : s.at("refused").as_array()) {
            const json::Object& o = a.as_object();
            out << "    refused  "
                << (o.at("style").as_string().empty() ? "-" : o.at("style").as_string())
                << " (record " << o.at("seq").as_int() << "): " << o.at("reason").as_string()
                << "\n";
        }
    }
    out << "\nclients (inbound: motions to transfer; outbound: transferred motions)\n";
    if (r.at("clients").as_object().empty()) out << "  none\n";
    for (const auto& [name, value] : r.at("clients").as_object()) {
        const json::Object& c = value.as_object();
        out << "  " << name << ": " << c.at("transfers_accepted").as_int()
            << " transfer(s) accepted, " << c.at("transfers_refused").as_array().size()
            << " refused, " << c.at("motions_sent").as_int() << " motion(s) sent back ("
            << c.at("motion_bytes_sent").as_int() << " bytes), "
            << c.at("transfers_failed").as_int() << " failed\n";
        for (const json::Value& a : c.at("transfers_refused").as_array()) {
            const json::Object& o = a.as_object();
            out << "    refused " << o.at("from").as_string() << " -> " << o.at("to").as_string()
                << " (record " << o.at("seq").as_int() << "): " << o.at("reason").as_string()
                << "\n";
        }
    }
    out << "\nworkers (inbound: transferred motions; outbound: motions and models)\n";
    if (r.at("workers").as_object().empty()) out << "  none\n";
    for (const auto& [name, value] : r.at("workers").as_object()) {
        const json::Object& w = value.as_object();
        out << "  " << name << ": ready " << w.at("ready").as_int() << " time(s), "
            << w.at("jobs_sent").as_int() << " job(s) sent, " << w.at("replies").as_int()
            << " repl(ies), lost " << w.at("lost").as_int() << " time(s), "
            << w.at("model_chunks").as_int() << " model chunk(s) (" << w.at("model_bytes").as_int()
            << " bytes), " << w.at("refused").as_int() << " refused, re-run checks "
            << w.at("checks_passed").as_int() << " passed, " << w.at("checks_failed").as_int()
            << " failed\n";
    }
    out << "\ntransfers (who ran each): " << r.at("transfers").as_array().size() << "\n";
    for (const json::Value& a : r.at("transfers").as_array()) {
        const json::Object& o = a.as_object();
        out << "  record " << o.at("seq").as_int() << " " << o.at("client").as_string() << " "
            << o.at("from").as_string() << " -> " << o.at("to").as_string() << " (request "
            << o.at("request_seq").as_string() << "): " << o.at("decision").as_string()
            << ", ran on " << o.at("ran_on").as_string() << "\n";
    }
    out << "\nrefused connections (keys not on the allowlist or revoked): "
        << r.at("refused_connections").as_array().size() << "\n";
    for (const json::Value& a : r.at("refused_connections").as_array()) {
        const json::Object& o = a.as_object();
        out << "  record " << o.at("seq").as_int() << " " << o.at("time").as_string() << " from "
            << o.at("address").as_string() << ": " << o.at("reason").as_string() << "\n";
    }
    out << "\nmalformed messages:";
    if (r.at("malformed").as_object().empty()) out << " none";
    out << "\n";
    for (const auto& [peer, count] : r.at("malformed").as_object()) {
        out << "  " << peer << ": " << count.as_int() << "\n";
    }
    out << "\noperator and recovery actions: " << r.at("operator").as_array().size() << "\n";
    for (const json::Value& a : r.at("operator").as_array()) {
        const json::Object& o = a.as_object();
        out << "  record " << o.at("seq").as_int() << " " << o.at("kind").as_string() << ": "
            << o.at("reason").as_string() << "\n";
    }
    out << "\nother messages:";
    if (r.at("other").as_object().empty()) out << " none";
    out << "\n";
    for (const auto& [key, count] : r.at("other").as_object()) {
        out << "  " << key << ": " << count.as_int() << "\n";
    }
    return out.str();
}

}  // namespace sb::coord
