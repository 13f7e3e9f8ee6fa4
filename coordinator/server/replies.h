#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>
#include <zmq.hpp>

#include "common/net/protocol.h"
#include "common/util/status.h"

// The frames of the server's replies, and how a reply built off the loop thread (the registry
// and transfer threads) reaches it: pushed to the loop's inproc PULL socket with the peer's
// routing id first; the loop forwards it on the ROUTER (forward_outgoing).
namespace sb::coord {

// A message to send to one peer, built off the loop thread.
struct Outgoing {
    std::string routing_id;
    std::vector<std::string> frames;
};

// The error reply to request `id`: the status's wire code and its message, made safe to send.
std::vector<std::string> error_frames(uint64_t id, const Status& status);
// The reply `body` (and its payload, if any) to request `id`.
std::vector<std::string> reply_frames(uint64_t id, net::ReplyBody body,
                                      std::string_view payload = {});

// To the loop thread (a PUSH socket connected to its PULL), which forwards it to the peer.
void push_outgoing(zmq::socket_t& socket, const Outgoing& outgoing);
// Sends every reply waiting on `replies` (the loop's PULL) to its peer on `router`.
void forward_outgoing(zmq::socket_t& replies, zmq::socket_t& router);

}  // namespace sb::coord
