// SPDX-License-Identifier: Apache-2.0
// A float that counts the arithmetic done on it, for cpu_baseline's FLOPs per texel: the model
// (kernels/sparkle_model.h) compiled with `real` = Counted runs exactly the float model's
// operations, and `tally` says how many of each kind (one thread at a time).
#pragma once
#include <cmath>
#include <cstdint>

namespace flop_count {

struct Tally {
    uint64_t add = 0, mul = 0, div = 0, compare = 0;                  // +, −; ×; ÷; <, >, fmin, fmax …
    uint64_t sqrt = 0, exp = 0, log = 0, trig = 0, inverse_trig = 0;  // calls
    uint64_t other = 0;                                               // floor, fabs
};
inline thread_local Tally tally;

struct Counted {
    float v;
    Counted() = default;
    constexpr Counted(float x) : v(x) {}
    constexpr Counted(double x) : v(float(x)) {}
    constexpr Counted(int x) : v(float(x)) {}
    explicit operator int() const { return int(v); }
    explicit operator float() const { return v; }
    explicit operator double() const { return v; }
    Counted& operator+=(Counted b) {
        ++tally.add;
        v += b.v;
        return *this;
    }
    Counted& operator-=(Counted b) {
        ++tally.add;
        v -= b.v;
        return *this;
    }
    Counted& operator*=(Counted b) {
        ++tally.mul;
        v *= b.v;
        return *this;
    }
    Counted& operator/=(Counted b) {
        ++tally.div;
        v /= b.v;
        return *this;
    }
};

inline Counted operator+(Counted a, Counted b) { return ++tally.add, Counted(a.v + b.v); }
inline Counted operator-(Counted a, Counted b) { return ++tally.add, Counted(a.v - b.v); }
inline Counted operator*(Counted a, Counted b) { return ++tally.mul, Counted(a.v * b.v); }
inline Counted operator/(Counted a, Counted b) { return ++tally.div, Counted(a.v / b.v); }
inline Counted operator-(Counted a) { return -a.v; }
inline bool operator<(Counted a, Counted b) { return ++tally.compare, a.v < b.v; }
inline bool operator>(Counted a, Counted b) { return ++tally.compare, a.v > b.v; }
inline bool operator<=(Counted a, Counted b) { return ++tally.compare, a.v <= b.v; }
inline bool operator>=(Counted a, Counted b) { return ++tally.compare, a.v >= b.v; }
inline bool operator==(Counted a, Counted b) { return ++tally.compare, a.v == b.v; }
inline bool operator!=(Counted a, Counted b) { return ++tally.compare, a.v != b.v; }

inline Counted sqrt(Counted a) { return ++tally.sqrt, Counted(std::sqrt(a.v)); }
inline Counted exp(Counted a) { return ++tally.exp, Counted(std::exp(a.v)); }
inline Counted expm1(Counted a) { return ++tally.exp, Counted(std::expm1(a.v)); }
inline Counted erfc(Counted a) { return ++tally.exp, Counted(std::erfc(a.v)); }
inline Counted log(Counted a) { return ++tally.log, Counted(std::log(a.v)); }
inline Counted log1p(Counted a) { return ++tally.log, Counted(std::log1p(a.v)); }
inline Counted pow(Counted a, Counted b) { return tally.exp += 1, tally.log += 1, Counted(std::pow(a.v, b.v)); }
inline Counted sin(Counted a) { return ++tally.trig, Counted(std::sin(a.v)); }
inline Counted cos(Counted a) { return ++tally.trig, Counted(std::cos(a.v)); }
inline Counted acos(Counted a) { return ++tally.inverse_trig, Counted(std::acos(a.v)); }
inline Counted asin(Counted a) { return ++tally.inverse_trig, Counted(std::asin(a.v)); }
inline Counted atan(Counted a) { return ++tally.inverse_trig, Counted(std::atan(a.v)); }
inline Counted atan2(Counted a, Counted b) { return ++tally.inverse_trig, Counted(std::atan2(a.v, b.v)); }
inline Counted floor(Counted a) { return ++tally.other, Counted(std::floor(a.v)); }
inline Counted fabs(Counted a) { return ++tally.other, Counted(std::fabs(a.v)); }
inline Counted fmax(Counted a, Counted b) { return ++tally.compare, Counted(std::fmax(a.v, b.v)); }
inline Counted fmin(Counted a, Counted b) { return ++tally.compare, Counted(std::fmin(a.v, b.v)); }

}  // namespace flop_count
