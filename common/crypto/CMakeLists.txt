# Ed25519 keys and signatures over OpenSSL: what bundles (signing) and net (identities) share.
sb_add_library(sb_crypto SOURCES ed25519.cpp PUBLIC sb_util PRIVATE OpenSSL::Crypto)
