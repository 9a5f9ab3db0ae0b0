# Firmware build for the Arduino Mega 2560 (ATmega2560, 16 MHz) with Debian's toolchain, plus the
# simavr harness that runs the built ELF in lock-step with a host process (sim/imrac_simavr.c).
#
#   make -C firmware          build/imrac_exo.elf, build/imrac_exo.hex, size check, harness
#   make -C firmware size     print the flash/RAM figures and check them against the budgets
#   make -C firmware clean
#
# Needs (Debian 12): gcc-avr avr-libc binutils-avr arduino-core-avr (the Arduino core, variant
# `mega`), and for the harness gcc + libsimavr-dev. arduino-cli is not needed (nor in Debian).
# Flash the result with avrdude (the Mega's stk500v2 bootloader):
#   avrdude -p atmega2560 -c wiring -P /dev/ttyACM0 -b 115200 -D \
#     -U flash:w:firmware/build/imrac_exo.hex:i
#
# The build writes only under build/. Two makes at once in the same tree are not safe: callers
# that may race (the tests) serialise on `flock build/.lock make -C firmware`.

# ---- budgets (the size check fails the build if exceeded) -------------------------------------
# Flash: program text + initialised data, of 256 KiB (minus the 8 KiB bootloader).
FLASH_BUDGET := 16384
# Static RAM: .data + .bss, of 8 KiB; the rest is the stack's (ISRs, frames, Serial buffers are
# static and counted here).
RAM_BUDGET := 1024

# ---- toolchain and paths ----------------------------------------------------------------------
ARDUINO_DIR ?= /usr/share/arduino/hardware/arduino/avr
CORE_DIR := $(ARDUINO_DIR)/cores/arduino
VARIANT_DIR := $(ARDUINO_DIR)/variants/mega
SKETCH_DIR := imrac_exo
SIM_DIR := sim
BUILD := build

AVR_CC := avr-gcc
AVR_CXX := avr-g++
AVR_OBJCOPY := avr-objcopy
AVR_SIZE := avr-size
AVR_AR := avr-gcc-ar
HOST_CC ?= cc

MCU := atmega2560
F_CPU := 16000000L
# As the Arduino IDE 1.8.x passes them for arduino:avr:mega (cpu=atmega2560).
DEFS := -DF_CPU=$(F_CPU) -DARDUINO=10807 -DARDUINO_AVR_MEGA2560 -DARDUINO_ARCH_AVR
INCS := -I$(CORE_DIR) -I$(VARIANT_DIR)
# -flto as the Arduino IDE (and arduino-mk) use it with gcc > 4.9: smaller and faster code.
COMMON := -mmcu=$(MCU) -Os -g -flto -ffunction-sections -fdata-sections -MMD -MP $(DEFS) $(INCS)
CXXSTD := -std=gnu++11 -fno-exceptions -fno-threadsafe-statics
# The sketch's own files: every warning is an error.
SKETCH_WARN := -Wall -Wextra -Werror
# Debian's core (1.8.7) with gcc-avr 5.4: WString.cpp needs DECIMAL_DIG, which that avr-libc's
# <float.h> lacks; the core is the Arduino IDE's, compiled as the IDE does (-fpermissive, no -Werror).
CORE_FLAGS := -DDECIMAL_DIG=__DECIMAL_DIG__
LDFLAGS_AVR := -mmcu=$(MCU) -Os -g -flto -fuse-linker-plugin -Wl,--gc-sections

SKETCH_OBJS := $(BUILD)/sketch/imrac_exo.ino.o $(BUILD)/sketch/firmware_logic.cpp.o \
	$(BUILD)/sketch/protocol.cpp.o

# The whole core, as the IDE builds it (the USB device files compile to nothing on the Mega);
# --gc-sections drops what the sketch does not use.
CORE_C := $(wildcard $(CORE_DIR)/*.c)
CORE_CXX := $(wildcard $(CORE_DIR)/*.cpp)
CORE_S := $(wildcard $(CORE_DIR)/*.S)
CORE_OBJS := $(patsubst $(CORE_DIR)/%,$(BUILD)/core/%.o,$(CORE_C) $(CORE_CXX) $(CORE_S))

ELF := $(BUILD)/imrac_exo.elf
HEX := $(BUILD)/imrac_exo.hex
HARNESS := $(BUILD)/imrac_simavr

# simavr 1.6: its .pc names libelf, which has no .pc on Debian; libsimavr.so links libelf itself.
SIMAVR_CFLAGS ?= -I/usr/include/simavr
SIMAVR_LIBS ?= -lsimavr
HOST_CFLAGS ?= -O2 -g -std=gnu11 -Wall -Wextra -Werror

.PHONY: all firmware harness size clean
.DELETE_ON_ERROR:

all: firmware size harness

firmware: $(ELF) $(HEX)

harness: $(HARNESS)

$(BUILD)/sketch/imrac_exo.ino.o: $(SKETCH_DIR)/imrac_exo.ino
	@mkdir -p $(@D)
	$(AVR_CXX) $(COMMON) $(CXXSTD) $(SKETCH_WARN) -I$(SKETCH_DIR) -x c++ -c $< -o $@

$(BUILD)/sketch/%.cpp.o: $(SKETCH_DIR)/%.cpp
	@mkdir -p $(@D)
	$(AVR_CXX) $(COMMON) $(CXXSTD) $(SKETCH_WARN) -I$(SKETCH_DIR) -c $< -o $@

$(BUILD)/core/%.c.o: $(CORE_DIR)/%.c
	@mkdir -p $(@D)
	$(AVR_CC) $(COMMON) -std=gnu11 $(CORE_FLAGS) -c $< -o $@

$(BUILD)/core/%.cpp.o: $(CORE_DIR)/%.cpp
	@mkdir -p $(@D)
	$(AVR_CXX) $(COMMON) $(CXXSTD) -fpermissive $(CORE_FLAGS) -c $< -o $@

$(BUILD)/core/%.S.o: $(CORE_DIR)/%.S
	@mkdir -p $(@D)
	$(AVR_CC) $(COMMON) -x assembler-with-cpp -c $< -o $@

$(BUILD)/core.a: $(CORE_OBJS)
	@rm -f $@
	$(AVR_AR) rcs $@ $^

$(ELF): $(SKETCH_OBJS) $(BUILD)/core.a
	$(AVR_CC) $(LDFLAGS_AVR) -o $@ $(SKETCH_OBJS) $(BUILD)/core.a -lm

$(HEX): $(ELF)
	$(AVR_OBJCOPY) -O ihex -R .eeprom $< $@

# Flash = .text + .data (the initialisers live in flash); RAM = .data + .bss.
size: $(ELF)
	@$(AVR_SIZE) -A $< | awk -v fb=$(FLASH_BUDGET) -v rb=$(RAM_BUDGET) ' \
	  $$1 == ".text" { t = $$2 } $$1 == ".data" { d = $$2 } $$1 == ".bss" { b = $$2 } \
	  END { f = t + d; r = d + b; \
	    printf "imrac_exo.elf: flash %d B (budget %d B of 262144 B), static RAM %d B (budget %d B of 8192 B)\n", \
	      f, fb, r, rb; \
	    if (f > fb) { print "flash budget exceeded" > "/dev/stderr"; exit 1 } \
	    if (r > rb) { print "RAM budget exceeded" > "/dev/stderr"; exit 1 } }'

$(HARNESS): $(SIM_DIR)/imrac_simavr.c
	@mkdir -p $(@D)
	$(HOST_CC) $(HOST_CFLAGS) $(SIMAVR_CFLAGS) -o $@ $< $(SIMAVR_LIBS)

clean:
	rm -rf $(BUILD)

-include $(SKETCH_OBJS:.o=.d) $(CORE_OBJS:.o=.d)
