/* Memory map of the ARM MPS2 board with the AN500 FPGA image (Cortex-M7), as QEMU's machine
   mps2-an500 models it (ARM AN500, section 3.2): ZBT SSRAM1 at 0x00000000 holds the code and
   the vector table (read as flash here), ZBT SSRAM2/3 at 0x20000000 the data, 4 MiB each.
   A real Cortex-M7 part has less of both; the figures per tick are in docs/performance.md. */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}

STACK_SIZE = 0x4000;  /* 16 KiB, painted at reset so that main.c can measure the tick's use */

ENTRY(Reset_Handler)

SECTIONS
{
  .vectors : { KEEP(*(.vectors)) } > FLASH
  .text : { *(.text .text.*) } > FLASH
  .rodata : { . = ALIGN(8); *(.rodata .rodata.*) } > FLASH
  .ARM.exidx : { *(.ARM.exidx .ARM.exidx.* .gnu.linkonce.armexidx.*) } > FLASH
  .data : ALIGN(8) { _sdata = .; *(.data .data.*) . = ALIGN(8); _edata = .; } > RAM AT > FLASH
  _sidata = LOADADDR(.data);
  .bss (NOLOAD) : ALIGN(8) { _sbss = .; *(.bss .bss.*) *(COMMON) . = ALIGN(8); _ebss = .; } > RAM
  .stack (NOLOAD) : ALIGN(8) { _stack_bottom = .; . += STACK_SIZE; _stack_top = .; } > RAM
}
