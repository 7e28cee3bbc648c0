# The STM32 firmware in C: native shared library for the loop, cross build for the
# STM32F405, QEMU boot. Generated code (Q tables, MAVLink, CAN codec, target data) goes to
# $(BUILD) and is never committed. docs/firmware_c.md describes every target.
#
#   make native        build/firmware_c/native/libtasr_fw.so (loaded by firmware_py.stm32.c_law)
#   make nofloat       the control path compiled with no floating-point registers (host)
#   make stm32         build/firmware_c/stm32/tasr_fw.elf + flash/RAM use against the part
#   make qemu          boot the ELF under qemu-system-arm -M netduinoplus2, USART1 on stdio
#   make stm32-app     the firmware app's objects cross-compiled for the part, and their size
#   make stm32-app-image REPLAY=run.mcap [REPLAY_TICKS=N]
#                      the app image: the whole app on the recording's first N ticks
#   make qemu-app      boot the app image under QEMU (its checksum and cycles on stdio)
#   make stm32-rt RT_SCENARIO=scenario.json [RT_OUT=DIR]
#                      the real-time image: the whole app on USART1 (MAVLink), USART2
#                      (SLCAN: the CAN port under QEMU), USART3 (bench line), SysTick 50 Hz
#
# VECTORS=DIR selects the golden vectors compiled into the STM32 image (default: the 100 s
# spiral, exported with `tasr-fil vectors spiral` into $(BUILD)/vectors); STM32_OUT=DIR
# where the image is built (default $(BUILD)/stm32).

ROOT := $(abspath $(dir $(lastword $(MAKEFILE_LIST)))/..)
FW := $(ROOT)/firmware_c
BUILD ?= $(ROOT)/build/firmware_c
PYTHON ?= $(if $(wildcard $(ROOT)/.venv/bin/python),$(ROOT)/.venv/bin/python,python3)
ifeq ($(origin CC),default)
CC := gcc
endif
ARM_PREFIX ?= arm-none-eabi-
QEMU ?= qemu-system-arm
# under -icount each instruction advances QEMU's virtual time by 2^shift ns
QEMU_ICOUNT_SHIFT ?= 3
VECTORS ?= $(BUILD)/vectors

GEN := $(BUILD)/gen
NATIVE := $(BUILD)/native
STM32_OUT ?= $(BUILD)/stm32
STM32 := $(STM32_OUT)

# the control path: integer-only, checked by `make nofloat` and the tests
LAW_SRC := qmath.c cmsis_dsp.c leso.c td.c control.c allocation.c pwm.c chain.c
FW_SRC := $(LAW_SRC) edge.c
# the firmware app around the law: health checks, the signing clock, the MAVLink and CAN
# links on the generated codecs, the state machine (their float edge is app.py's, in double)
APP_SRC := health.c signing_time.c mavlink_link.c can_link.c app.c
HEADERS := $(wildcard $(FW)/include/tasr/*.h)

WARN := -Wall -Wextra -Wshadow -Wstrict-prototypes -Werror=double-promotion \
        -Werror=float-conversion -Werror=implicit-function-declaration
CFLAGS_COMMON := -std=c99 -O2 $(WARN) -I$(FW)/include -I$(GEN)

.PHONY: native nofloat stm32 stm32-app stm32-app-image stm32-rt qemu qemu-app gen clean FORCE
.DELETE_ON_ERROR:

native: $(NATIVE)/libtasr_fw.so

# --- generated code -----------------------------------------------------------------------

gen: $(GEN)/qtables_gen.h $(GEN)/mavlink/common/mavlink.h $(GEN)/can/tasr_can.c \
     $(GEN)/codec_glue.c

$(GEN)/qtables_gen.h: $(ROOT)/firmware_py/stm32/qtables.py
	@mkdir -p $(@D)
	$(PYTHON) -m firmware_py.stm32.qtables > $@.tmp && mv $@.tmp $@

MAVLINK_XML := $(shell $(PYTHON) -c "import pymavlink, os; \
    print(os.path.join(os.path.dirname(pymavlink.__file__), 'dialects', 'v20', 'common.xml'))")

$(GEN)/mavlink/common/mavlink.h: $(MAVLINK_XML)
	@rm -rf $(GEN)/mavlink && mkdir -p $(GEN)
	$(PYTHON) -m pymavlink.tools.mavgen --lang C --wire-protocol 2.0 \
	    --output $(GEN)/mavlink $(MAVLINK_XML) > $(GEN)/mavgen.log

$(GEN)/can/tasr_can.c: $(ROOT)/protocols/tasr.dbc
	@mkdir -p $(GEN)/can
	$(PYTHON) -m cantools generate_c_source --no-floating-point-numbers \
	    --database-name tasr_can --output-directory $(GEN)/can $< > /dev/null

$(GEN)/codec_glue.c: $(FW)/tools/gen_codec_glue.py $(ROOT)/protocols/tasr.dbc \
                     $(ROOT)/protocols/mavlink_codec.py $(ROOT)/protocols/mavlink_messages.py \
                     $(ROOT)/protocols/can_codec.py
	@mkdir -p $(@D)
	$(PYTHON) $(FW)/tools/gen_codec_glue.py $@

# --- native shared library (the law in the loop, the codecs for their tests) -----------------

NATIVE_OBJ := $(addprefix $(NATIVE)/,$(FW_SRC:.c=.o) $(APP_SRC:.c=.o)) $(NATIVE)/api.o \
              $(NATIVE)/host_app.o $(NATIVE)/tasr_can.o $(NATIVE)/codec_glue.o

# the app's sources see the generated MAVLink library as system headers (its own warnings
# are not this code's), and keep every double operation as written (no fused multiply-add)
APP_CFLAGS := -isystem $(GEN)/mavlink -ffp-contract=off

$(NATIVE)/%.o: $(FW)/src/%.c $(HEADERS) $(GEN)/qtables_gen.h $(GEN)/mavlink/common/mavlink.h
	@mkdir -p $(@D)
	$(CC) $(CFLAGS_COMMON) $(APP_CFLAGS) -fPIC -c $< -o $@

$(NATIVE)/api.o: $(FW)/host/api.c $(HEADERS)
	@mkdir -p $(@D)
	$(CC) $(CFLAGS_COMMON) -fPIC -c $< -o $@

$(NATIVE)/host_app.o: $(FW)/host/host_app.c $(HEADERS) $(GEN)/mavlink/common/mavlink.h
	@mkdir -p $(@D)
	$(CC) $(CFLAGS_COMMON) $(APP_CFLAGS) -fPIC -c $< -o $@

$(NATIVE)/tasr_can.o: $(GEN)/can/tasr_can.c
	@mkdir -p $(@D)
	$(CC) -std=c99 -O2 -fPIC -I$(GEN)/can -c $< -o $@

$(NATIVE)/codec_glue.o: $(GEN)/codec_glue.c $(GEN)/mavlink/common/mavlink.h $(GEN)/can/tasr_can.c
	@mkdir -p $(@D)
	$(CC) -std=c99 -O2 -fPIC -Wno-address-of-packed-member -I$(GEN)/can -I$(GEN)/mavlink \
	    -I$(FW)/include -c $< -o $@

$(NATIVE)/libtasr_fw.so: $(NATIVE_OBJ)
	$(CC) -shared -o $@.tmp $^ -lm && mv $@.tmp $@

# --- no float in the control path (host: no FP registers at all) -----------------------------

nofloat: $(GEN)/qtables_gen.h
	@mkdir -p $(BUILD)/nofloat
	@for f in $(LAW_SRC); do \
	    $(CC) $(CFLAGS_COMMON) -mgeneral-regs-only -c $(FW)/src/$$f \
	        -o $(BUILD)/nofloat/$${f%.c}.o || exit 1; \
	done
	@echo "nofloat: $(LAW_SRC) compile without floating-point registers"

# --- STM32F405 (Cortex-M4F, 168 MHz, 1 MB flash, 128 KB SRAM + 64 KB CCM) --------------------

ARM_CC := $(ARM_PREFIX)gcc
ARM_FLAGS := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
ARM_CFLAGS := $(ARM_FLAGS) -std=c99 -O2 $(WARN) -ffunction-sections -fdata-sections \
              -ffreestanding -I$(FW)/include -I$(GEN) -I$(STM32)/gen -I$(FW)/stm32 \
              -DTASR_QEMU_EXIT
ARM_LDFLAGS := $(ARM_FLAGS) -T$(FW)/stm32/stm32f405.ld -nostartfiles --specs=nano.specs \
               -Wl,--gc-sections -Wl,-Map=$(STM32)/tasr_fw.map

STM32_OBJ := $(addprefix $(STM32)/,$(FW_SRC:.c=.o)) $(STM32)/startup.o $(STM32)/board.o \
             $(STM32)/main.o
# the control path uses no floating-point register at all: a float there does not compile
$(addprefix $(STM32)/,$(LAW_SRC:.c=.o)): ARM_LAW_FLAGS := -mgeneral-regs-only

# which vectors the image holds: rewritten only when the set (its path or manifest) changes
$(STM32)/gen/vectors.id: $(VECTORS)/manifest.json FORCE
	@mkdir -p $(@D)
	@{ echo "$(abspath $(VECTORS))"; cksum < $(VECTORS)/manifest.json; } > $@.tmp
	@if cmp -s $@.tmp $@; then rm $@.tmp; else mv $@.tmp $@; fi

$(STM32)/gen/target_data.h: $(FW)/tools/gen_target_data.py $(STM32)/gen/vectors.id
	@mkdir -p $(@D)
	$(PYTHON) $(FW)/tools/gen_target_data.py $(VECTORS) $@

$(BUILD)/vectors/manifest.json:
	$(PYTHON) -m hil_bridge vectors spiral --out $(BUILD)/vectors --no-check

$(STM32)/%.o: $(FW)/src/%.c $(HEADERS) $(GEN)/qtables_gen.h
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) $(ARM_LAW_FLAGS) -c $< -o $@

$(STM32)/%.o: $(FW)/stm32/%.c $(HEADERS) $(wildcard $(FW)/stm32/*.h) $(STM32)/gen/target_data.h
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) -c $< -o $@

$(STM32)/tasr_fw.elf: $(STM32_OBJ) $(FW)/stm32/stm32f405.ld
	$(ARM_CC) $(ARM_LDFLAGS) $(STM32_OBJ) -o $@

stm32: $(STM32)/tasr_fw.elf
	@$(PYTHON) $(FW)/tools/size_report.py $(STM32)/tasr_fw.elf $(ARM_PREFIX)

# the app is not linked into the golden-vector image yet: compiled here for the part, every
# warning an error, so that it stays buildable for the board
STM32_APP_OBJ := $(addprefix $(STM32)/app/,$(APP_SRC:.c=.o))

$(STM32)/app/%.o: $(FW)/src/%.c $(HEADERS) $(GEN)/mavlink/common/mavlink.h $(GEN)/qtables_gen.h
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) -Werror $(APP_CFLAGS) -c $< -o $@

stm32-app: $(STM32_APP_OBJ)
	@$(ARM_PREFIX)size $(STM32_APP_OBJ)

# --- the app image: the whole app on a replay HAL, recorded I/O in flash ------------------------

REPLAY_TICKS ?= 1000
APP_IMG := $(STM32)/app-image
APP_IMG_OBJ := $(addprefix $(STM32)/,$(FW_SRC:.c=.o)) $(STM32_APP_OBJ) \
               $(APP_IMG)/tasr_can.o $(APP_IMG)/codec_glue.o $(APP_IMG)/startup.o \
               $(APP_IMG)/board.o $(APP_IMG)/app_main.o

# which recording the image holds: rewritten only when the file or the tick count changes
$(APP_IMG)/gen/replay.id: FORCE
	@test -n "$(REPLAY)" || { echo "stm32-app-image needs REPLAY=recording.mcap"; exit 2; }
	@mkdir -p $(@D)
	@{ echo "$(abspath $(REPLAY)) $(REPLAY_TICKS)"; cksum < $(REPLAY); } > $@.tmp
	@if cmp -s $@.tmp $@; then rm $@.tmp; else mv $@.tmp $@; fi

$(APP_IMG)/gen/app_replay.h: $(FW)/tools/gen_app_replay.py $(APP_IMG)/gen/replay.id
	@mkdir -p $(@D)
	$(PYTHON) $(FW)/tools/gen_app_replay.py $(REPLAY) $(REPLAY_TICKS) $@

$(APP_IMG)/tasr_can.o: $(GEN)/can/tasr_can.c
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_FLAGS) -std=c99 -O2 -ffunction-sections -fdata-sections -ffreestanding \
	    -I$(GEN)/can -c $< -o $@

$(APP_IMG)/codec_glue.o: $(GEN)/codec_glue.c $(GEN)/mavlink/common/mavlink.h
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_FLAGS) -std=c99 -O2 -ffunction-sections -fdata-sections -ffreestanding \
	    -Wno-address-of-packed-member -I$(GEN)/can -I$(GEN)/mavlink -I$(FW)/include -c $< -o $@

$(APP_IMG)/%.o: $(FW)/stm32/%.c $(HEADERS) $(wildcard $(FW)/stm32/*.h) $(APP_IMG)/gen/app_replay.h
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) $(APP_CFLAGS) -I$(APP_IMG)/gen -c $< -o $@

$(APP_IMG)/tasr_app.elf: $(APP_IMG_OBJ) $(FW)/stm32/stm32f405.ld
	$(ARM_CC) $(ARM_FLAGS) -T$(FW)/stm32/stm32f405.ld -nostartfiles --specs=nano.specs \
	    -Wl,--gc-sections -Wl,-Map=$(APP_IMG)/tasr_app.map $(APP_IMG_OBJ) -lm -o $@

stm32-app-image: $(APP_IMG)/tasr_app.elf
	@$(PYTHON) $(FW)/tools/size_report.py $(APP_IMG)/tasr_app.elf $(ARM_PREFIX)

qemu-app: $(APP_IMG)/tasr_app.elf
	$(QEMU) -M netduinoplus2 -nographic -monitor none -serial stdio \
	    -semihosting-config enable=on,target=native \
	    -icount shift=$(QEMU_ICOUNT_SHIFT),sleep=off -kernel $<

# --- the real-time image: the whole app on the board's peripherals, paced by SysTick ---------

RT_OUT ?= $(STM32)/rt
RT_IMG_OBJ := $(addprefix $(STM32)/,$(FW_SRC:.c=.o)) $(STM32_APP_OBJ) \
              $(APP_IMG)/tasr_can.o $(APP_IMG)/codec_glue.o $(RT_OUT)/startup.o \
              $(RT_OUT)/board.o $(RT_OUT)/rt_main.o

# which scenario the image is configured for: rewritten only when its file changes
$(RT_OUT)/gen/scenario.id: FORCE
	@test -n "$(RT_SCENARIO)" || { echo "stm32-rt needs RT_SCENARIO=scenario.json"; exit 2; }
	@mkdir -p $(@D)
	@{ echo "$(abspath $(RT_SCENARIO))"; cksum < $(RT_SCENARIO); } > $@.tmp
	@if cmp -s $@.tmp $@; then rm $@.tmp; else mv $@.tmp $@; fi

$(RT_OUT)/gen/rt_config.h: $(FW)/tools/gen_rt_config.py $(FW)/tools/gen_app_replay.py \
                           $(RT_OUT)/gen/scenario.id
	@mkdir -p $(@D)
	$(PYTHON) $(FW)/tools/gen_rt_config.py $(RT_SCENARIO) $@

$(RT_OUT)/%.o: $(FW)/stm32/%.c $(HEADERS) $(wildcard $(FW)/stm32/*.h) $(RT_OUT)/gen/rt_config.h \
               $(GEN)/mavlink/common/mavlink.h
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) -Werror $(APP_CFLAGS) -I$(RT_OUT)/gen -c $< -o $@

$(RT_OUT)/tasr_rt.elf: $(RT_IMG_OBJ) $(FW)/stm32/stm32f405.ld
	$(ARM_CC) $(ARM_FLAGS) -T$(FW)/stm32/stm32f405.ld -nostartfiles --specs=nano.specs \
	    -Wl,--gc-sections -Wl,-Map=$(RT_OUT)/tasr_rt.map $(RT_IMG_OBJ) -lm -o $@

stm32-rt: $(RT_OUT)/tasr_rt.elf
	@$(PYTHON) $(FW)/tools/size_report.py $(RT_OUT)/tasr_rt.elf $(ARM_PREFIX)

qemu: $(STM32)/tasr_fw.elf
	$(QEMU) -M netduinoplus2 -nographic -monitor none -serial stdio \
	    -semihosting-config enable=on,target=native \
	    -icount shift=$(QEMU_ICOUNT_SHIFT),sleep=off -kernel $<

clean:
	rm -rf $(BUILD)/native $(BUILD)/stm32 $(BUILD)/nofloat $(GEN)
