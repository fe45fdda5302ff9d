#pragma once
namespace flipcore {
const char* version();
}
