# Identities, the wire protocol and the ZeroMQ transport. Nothing here uses LibTorch.
sb_add_library(sb_net SOURCES identity.cpp mdp.cpp protocol.cpp statements.cpp transport.cpp
               uploader.cpp
               PUBLIC sb_crypto cppzmq PRIVATE spdlog::spdlog)
