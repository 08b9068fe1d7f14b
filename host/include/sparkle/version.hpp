#pragma once
namespace sparkle {
constexpr const char* kVersion = "0.1.0";
}
