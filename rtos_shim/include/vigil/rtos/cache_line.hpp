#pragma once
// One constant for "keep these apart": the producer's and the consumer's
// indices of a queue live on different cache lines, or every push would
// invalidate the line the consumer is polling (false sharing).
//
// Not std::hardware_destructive_interference_size: GCC warns that its value
// depends on -mtune and so is no ABI-stable constant for a header. 64 bytes
// is the line of every x86-64 part and of the Cortex-A72/A76 (Raspberry Pi
// 4/5) and Carmel/A78AE (Jetson) cores this firmware targets.
#include <cstddef>

namespace vigil::rtos {

inline constexpr std::size_t kCacheLineBytes = 64;

}  // namespace vigil::rtos
