# Ragno firmware: AVR images for both chips, host unit tests, fuzzers, timing.
#   make            build/master.{elf,hex}, build/leg.{elf,hex}, size check
#   make test       host unit tests (gcc, ASan/UBSan) incl. the shared vectors
#   make fuzz       libFuzzer on the parsers, FUZZ_SECONDS per target
#   make measure    simavr: time to hand 18 references to the six legs
#   make leg-check  simavr: the leg image's SPI, pulses, ADC and reflex
#   make header-check  the generated protocol header matches the spec
#   make flash      avrdude: the master, then each leg (PROGRAMMER, PORT; DRY_RUN=1
#                   prints the commands only); flash-master, flash-leg LEG=lf
SHELL := /bin/bash
BUILD := build
# The repository's venv when there is one: header-check imports ragno.
VENV_PYTHON := $(abspath ../.venv/bin/python)
PYTHON ?= $(if $(wildcard $(VENV_PYTHON)),$(VENV_PYTHON),python3)
VECTORS := ../tests/vectors/serial
FUZZ_SECONDS ?= 30

WARN := -Wall -Wextra -Werror -Wshadow -Wstrict-prototypes -Wpointer-arith \
	-Wcast-qual -Wundef
INC := -Icommon -Ihal -Imaster -Ileg
HEADERS := $(wildcard common/*.h hal/*.h master/*.h leg/*.h) Makefile

# ---- AVR images ---------------------------------------------------------
AVR_CC := avr-gcc
PKG_CONFIG ?= pkg-config
# simavr's headers are included by their own names (<sim_avr.h>,
# <avr/avr_mcu_section.h>), as they include each other; the directory comes
# from simavr.pc when pkg-config knows it. -isystem: their warnings are not
# ours to fix under -Werror.
SIMAVR_INC := $(or $(patsubst -I%,%,$(filter -I%,$(shell \
	$(PKG_CONFIG) --cflags-only-I simavr 2>/dev/null))),/usr/include/simavr)
AVR_CFLAGS := -std=gnu99 $(WARN) -Os -ffunction-sections -fdata-sections \
	-fshort-enums -isystem $(SIMAVR_INC)
# Keep the .mmcu section through --gc-sections, placed where simavr looks.
AVR_LDFLAGS := -Wl,--gc-sections -Wl,--undefined=_mmcu \
	-Wl,--section-start=.mmcu=0x910000

COMMON_SRC := common/rp_crc.c common/leg_link.c
MASTER_LOGIC := master/master.c master/config.c common/rp_parser.c $(COMMON_SRC)
LEG_LOGIC := leg/leg.c leg/servo.c $(COMMON_SRC)
MASTER_SRC := master/main.c hal/hal_avr_master.c hal/hal_avr_common.c $(MASTER_LOGIC)
LEG_SRC := leg/main.c hal/hal_avr_leg.c hal/hal_avr_common.c $(LEG_LOGIC)

# chip, clock, flash and RAM bytes, RAM kept free for the stack
MASTER_MCU := atmega128
MASTER_F := 16000000UL
MASTER_FLASH := 131072
MASTER_RAM := 4096
MASTER_STACK := 512
LEG_MCU := atmega8
LEG_F := 8000000UL
LEG_FLASH := 8192
LEG_RAM := 1024
LEG_STACK := 128

.PHONY: all size test fuzz measure leg-check header-check clean \
	flash flash-master flash-leg
all: $(BUILD)/master.hex $(BUILD)/leg.hex size

$(BUILD):
	@mkdir -p $@ $@/host $@/fuzz $@/sim

$(BUILD)/master.elf: $(MASTER_SRC) $(HEADERS) | $(BUILD)
	$(AVR_CC) -mmcu=$(MASTER_MCU) -DF_CPU=$(MASTER_F) $(AVR_CFLAGS) $(INC) \
		$(MASTER_SRC) $(AVR_LDFLAGS) -o $@

$(BUILD)/leg.elf: $(LEG_SRC) $(HEADERS) | $(BUILD)
	$(AVR_CC) -mmcu=$(LEG_MCU) -DF_CPU=$(LEG_F) $(AVR_CFLAGS) $(INC) \
		$(LEG_SRC) $(AVR_LDFLAGS) -o $@

# The .mmcu section is for simavr only: never flash it (simavr trap 10).
$(BUILD)/%.hex: $(BUILD)/%.elf
	avr-objcopy -O ihex -R .eeprom -R .mmcu -R .fuse -R .lock \
		-R .signature $< $@

# Fails when an image does not fit its chip (or leaves too little stack).
# avr-size -C reports flash (.text + .data) and static RAM (.data + .bss).
define check_size
	@out=$$(avr-size -C --mcu=$(2) $(1)); \
	prog=$$(awk '/^Program:/ {print $$2}' <<<"$$out"); \
	data=$$(awk '/^Data:/ {print $$2}' <<<"$$out"); \
	printf '%-12s %-10s flash %6d / %6d B  RAM %5d / %5d B\n' \
		$(notdir $(1)) $(2) $$prog $(3) $$data $(4); \
	if [ $$prog -gt $(3) ]; then \
		echo "$(1): flash $$prog B > $(3) B of the $(2)"; exit 1; fi; \
	if [ $$data -gt $$(( $(4) - $(5) )) ]; then \
		echo "$(1): RAM $$data B leaves < $(5) B of stack on the $(2)"; \
		exit 1; fi
endef

size: $(BUILD)/master.elf $(BUILD)/leg.elf
	$(call check_size,$(BUILD)/master.elf,$(MASTER_MCU),$(MASTER_FLASH),$(MASTER_RAM),$(MASTER_STACK))
	$(call check_size,$(BUILD)/leg.elf,$(LEG_MCU),$(LEG_FLASH),$(LEG_RAM),$(LEG_STACK))

# ---- host unit tests ------------------------------------------------------
HOST_CC ?= gcc
HOST_CFLAGS := -std=gnu99 $(WARN) -O1 -g -DRP_WANT_FIELD_TABLE \
	-fsanitize=address,undefined -fno-sanitize-recover=all \
	-fno-omit-frame-pointer
TEST_SRC := $(wildcard tests/test_*.c) tests/runner.c tests/fake_legs.c \
	hal/hal_host.c \
	$(sort $(MASTER_LOGIC) $(LEG_LOGIC))

$(BUILD)/host/vectors.inc: $(wildcard $(VECTORS)/*.json) tools/vectors2c.py \
		| $(BUILD)
	$(PYTHON) tools/vectors2c.py $(VECTORS) $@

$(BUILD)/host/test_runner: $(TEST_SRC) $(HEADERS) tests/runner.h \
		$(BUILD)/host/vectors.inc
	$(HOST_CC) $(HOST_CFLAGS) $(INC) -Itests -I$(BUILD)/host $(TEST_SRC) \
		-o $@

test: $(BUILD)/host/test_runner
	$(BUILD)/host/test_runner

# ---- fuzzing (clang libFuzzer + ASan/UBSan) --------------------------------
FUZZ_CC ?= clang
FUZZ_CFLAGS := -std=gnu99 $(WARN) -g -O1 -DRP_WANT_FIELD_TABLE \
	-fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all
FUZZERS := fuzz_parser fuzz_leg

FUZZ_SUPPORT := hal/hal_host.c tests/fake_legs.c \
	$(sort $(MASTER_LOGIC) $(LEG_LOGIC))

$(BUILD)/fuzz/%: fuzz/%.c $(FUZZ_SUPPORT) $(HEADERS) | $(BUILD)
	$(FUZZ_CC) $(FUZZ_CFLAGS) $(INC) -Itests $< $(FUZZ_SUPPORT) -o $@

# Seeds: the shared vectors' frames and streams, one file each.
$(BUILD)/fuzz/seeds/.done: $(wildcard $(VECTORS)/*.json) tools/seeds.py \
		| $(BUILD)
	$(PYTHON) tools/seeds.py $(VECTORS) $(BUILD)/fuzz/seeds
	@touch $@

fuzz: $(addprefix $(BUILD)/fuzz/,$(FUZZERS)) $(BUILD)/fuzz/seeds/.done
	@for f in $(FUZZERS); do \
		mkdir -p $(BUILD)/fuzz/corpus-$$f; \
		echo "== $$f for $(FUZZ_SECONDS) s"; \
		$(BUILD)/fuzz/$$f -max_total_time=$(FUZZ_SECONDS) \
			-max_len=1024 -timeout=5 -print_final_stats=1 \
			-artifact_prefix=$(BUILD)/fuzz/$$f- \
			$(BUILD)/fuzz/corpus-$$f $(BUILD)/fuzz/seeds \
			2>$(BUILD)/fuzz/$$f.log || \
			{ tail -40 $(BUILD)/fuzz/$$f.log; exit 1; }; \
		grep -E 'stat::number_of_executed_units|Done' \
			$(BUILD)/fuzz/$$f.log | tail -2; \
	done

# ---- timing in simavr ---------------------------------------------------------
SIM_LIBS := $(shell $(PKG_CONFIG) --libs-only-L simavr 2>/dev/null) \
	-lsimavr -lelf -lpthread -ldl -lutil

SIM_SUPPORT := common/rp_crc.c common/rp_parser.c common/leg_link.c

$(BUILD)/sim/spi_timing: sim/spi_timing.c $(SIM_SUPPORT) $(HEADERS) | $(BUILD)
	$(HOST_CC) -std=gnu99 $(WARN) -O2 -Icommon -isystem $(SIMAVR_INC) \
		$< $(SIM_SUPPORT) $(SIM_LIBS) -o $@

$(BUILD)/sim/leg_check: sim/leg_check.c $(SIM_SUPPORT) $(HEADERS) | $(BUILD)
	$(HOST_CC) -std=gnu99 $(WARN) -O2 -Icommon -isystem $(SIMAVR_INC) \
		$< $(SIM_SUPPORT) $(SIM_LIBS) -lm -o $@

measure: $(BUILD)/master.elf $(BUILD)/sim/spi_timing
	$(BUILD)/sim/spi_timing $(BUILD)/master.elf

# The leg image in simavr: SPI slave, pulses, ADC, reflex (smoke test).
leg-check: $(BUILD)/leg.elf $(BUILD)/sim/leg_check
	$(BUILD)/sim/leg_check $(BUILD)/leg.elf

header-check:
	cd .. && $(PYTHON) tools/codegen_serial.py --check

clean:
	rm -rf $(BUILD)

# ---- flashing (avrdude; docs/hardware.md) ----------------------------------
# Any avrdude programmer: usbasp, avrisp2 (PORT=usb or /dev/ttyACM0), arduino
# as ISP (PROGRAMMER=stk500v1 PORT=/dev/ttyUSB0 AVRDUDE_FLAGS=-b19200), ...
PROGRAMMER ?= usbasp
PORT ?= usb
AVRDUDE ?= avrdude
AVRDUDE_FLAGS ?=
# A new chip runs on its 1 MHz RC oscillator: ISP at <= 1/4 of that until the
# fuses select the crystal (-B: bit clock period, us), then fast.
SLOW_BITCLOCK ?= 10
FAST_BITCLOCK ?= 1
DRY_RUN ?=
LEGS := lf lm lr rf rm rr
LEG ?= lf
# Fuses (docs/hardware.md, "Fuses"), each verified after it is written.
# master ATmega128: lfuse 0x3F = external crystal > 8 MHz, slow rising power
# (CKSEL 1111, SUT 11), brown-out detection at 4.0 V (BODEN, BODLEVEL);
# hfuse 0xC1 = SPI programming on, CKOPT (full swing for 16 MHz), EESAVE (the
# configuration survives a chip erase), JTAG and OCD off (PF4..7 free), no
# boot loader; efuse 0xFF = M103C unprogrammed (ATmega128 mode, all its RAM),
# watchdog not forced on (WDTON).
MASTER_PART := m128
MASTER_FUSES := lfuse:w:0x3F:m hfuse:w:0xC1:m efuse:w:0xFF:m
# leg ATmega8: lfuse 0x3F = external 8 MHz crystal (CKSEL 1111, SUT 11), BOD
# 4.0 V; hfuse 0xD9 = the factory value (SPI programming on, reset pin kept,
# watchdog not forced on, CKOPT off: enough swing at 8 MHz, no boot loader).
LEG_PART := m8
LEG_FUSES := lfuse:w:0x3F:m hfuse:w:0xD9:m

ifeq ($(DRY_RUN),)
RUN :=
else
RUN := @echo
endif
AVRDUDE_BASE = $(AVRDUDE) -c $(PROGRAMMER) -P $(PORT) $(AVRDUDE_FLAGS)
# $(1) part, $(2) fuses, $(3) hex: fuses (verified), then erase, write,
# verify the flash (avrdude reads it back; a mismatch fails the target).
define avrdude_flash
	$(RUN) $(AVRDUDE_BASE) -p $(1) -B $(SLOW_BITCLOCK) \
		$(foreach f,$(2),-U $(f) -U $(subst :w:,:v:,$(f)))
	$(RUN) $(AVRDUDE_BASE) -p $(1) -B $(FAST_BITCLOCK) -e \
		-U flash:w:$(3):i -U flash:v:$(3):i
endef

# The dry run needs only the images' names: no build, no programmer.
FLASH_DEPS := $(if $(DRY_RUN),,$(BUILD)/master.hex $(BUILD)/leg.hex size)

flash-master: $(FLASH_DEPS)
	@echo "== master (ATmega128): programmer $(PROGRAMMER) on $(PORT)"
	$(call avrdude_flash,$(MASTER_PART),$(MASTER_FUSES),$(BUILD)/master.hex)

flash-leg: $(FLASH_DEPS)
	@case " $(LEGS) " in *" $(LEG) "*) ;; \
	*) echo "LEG=$(LEG): one of $(LEGS)"; exit 2;; esac
	@echo "== leg $(LEG) (ATmega8): programmer $(PROGRAMMER) on $(PORT)"
	$(call avrdude_flash,$(LEG_PART),$(LEG_FUSES),$(BUILD)/leg.hex)

# Each board has its own ISP header: the programmer moves from board to board.
flash: $(FLASH_DEPS)
	@$(MAKE) --no-print-directory flash-master
	@for leg in $(LEGS); do \
		if [ -z "$(DRY_RUN)" ]; then \
			read -r -p "connect the programmer to leg $$leg, Enter: " _; fi; \
		$(MAKE) --no-print-directory flash-leg LEG=$$leg || exit 1; \
	done
