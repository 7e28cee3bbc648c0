/* STM32F405RG/VG: 1 MB flash, 128 KB SRAM (112 + 16, contiguous), 64 KB CCM (core only).
 * Code and constants in flash; .data and .bss in SRAM with the main stack at its top.
 * .ccm (zeroed at reset, no DMA) is declared for data that wants the core-coupled RAM;
 * nothing is placed there yet: QEMU's netduinoplus2 does not model the CCM, and the image
 * is meant to run the same there as on the board. */
ENTRY(Reset_Handler)

MEMORY
{
    FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 1024K
    SRAM  (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
    CCM   (rw)  : ORIGIN = 0x10000000, LENGTH = 64K
}

_stack_size = 8K; /* [B] main stack reserve, checked against SRAM below */
_estack = ORIGIN(SRAM) + LENGTH(SRAM);

SECTIONS
{
    .isr_vector : { KEEP(*(.isr_vector)) } > FLASH

    .text :
    {
        *(.text .text.*)
        *(.rodata .rodata.*)
        . = ALIGN(4);
    } > FLASH

    .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > FLASH

    _sidata = LOADADDR(.data);
    .data :
    {
        . = ALIGN(4);
        _sdata = .;
        *(.data .data.*)
        . = ALIGN(4);
        _edata = .;
    } > SRAM AT > FLASH

    .bss (NOLOAD) :
    {
        . = ALIGN(4);
        _sbss = .;
        *(.bss .bss.*)
        *(COMMON)
        . = ALIGN(4);
        _ebss = .;
    } > SRAM

    .ccm (NOLOAD) :
    {
        . = ALIGN(4);
        _sccm = .;
        *(.ccm .ccm.*)
        . = ALIGN(4);
        _eccm = .;
    } > CCM

    ASSERT(_ebss + _stack_size <= _estack, "SRAM overflow: .data + .bss + stack > 128 KB")
}
