#include "commands.h"

int main(int argc, char** argv) { return handeye::app::RunHandeye(argc, argv); }
