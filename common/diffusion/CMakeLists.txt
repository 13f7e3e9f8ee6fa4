# Noise schedule (model role); DDIM, the bridge and KMCG (transfer role).
target_sources(sb_common PRIVATE
    schedule.cpp)
