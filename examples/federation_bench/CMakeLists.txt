# federation_bench: upload throughput of a bundle and transfer latency through the coordinator
# versus local, on 127.0.0.1 with real keys and sockets (docs/benchmarks.md).
add_executable(federation_bench main.cpp)
target_link_libraries(federation_bench PRIVATE sb_coord_commands sb_synth)
sb_set_warnings(federation_bench)
sb_use_torch_pch(federation_bench)
