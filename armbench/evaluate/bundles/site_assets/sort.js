// Make every table of class "sortable" sortable by clicking a column header (tablesort).
document.querySelectorAll("table.sortable").forEach(function (table) {
  new Tablesort(table);
});
