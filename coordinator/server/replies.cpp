#include "coordinator/server/replies.h"

#include <iterator>
#include <zmq_addon.hpp>

#include "common/net/transport.h"

namespace sb::coord {

std::vector<std::string> error_frames(uint64_t id, const Status& status) {
    net::Reply reply;
    reply.id = id;
    reply.body = net::ErrorReply{net::error_code_for(status), net::safe_message(status.message())};
    return net::encode_reply(reply);
}

std::vector<std::string> reply_frames(uint64_t id, net::ReplyBody body, std::string_view payload) {
    net::Reply reply;
    reply.id = id;
    reply.body = std::move(body);
    reply.payload = payload;
    return net::encode_reply(reply);
}

void push_outgoing(zmq::socket_t& socket, const Outgoing& outgoing) {
    std::vector<zmq::const_buffer> parts{zmq::buffer(outgoing.routing_id)};
    for (const std::string& frame : outgoing.frames) parts.push_back(zmq::buffer(frame));
    (void)zmq::send_multipart(socket, parts);
}

void forward_outgoing(zmq::socket_t& replies, zmq::socket_t& router) {
    while (true) {
        std::vector<zmq::message_t> parts;  // routing id, then the reply's frames
        if (!zmq::recv_multipart(replies, std::back_inserter(parts), zmq::recv_flags::dontwait)) {
            return;
        }
        std::vector<std::string> frames;
        for (size_t i = 1; i < parts.size(); ++i) frames.push_back(parts[i].to_string());
        net::send_to(router, parts[0].to_string(), frames);
    }
}

}  // namespace sb::coord
